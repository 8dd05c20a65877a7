# Photocollage scaled out: Redis as the broker, PostgreSQL as the database, a one-shot
# migration, the API and any number of workers sharing the data volume.
#   docker compose up --scale worker=4        # then open http://localhost:8000/
#   docker compose run --rm cli make /data/target.jpg --library /data/store -o /data/out.png
# Without Docker the same service runs on its embedded default: `make run`.
x-photocollage: &photocollage
  build: .
  image: photocollage:latest
  environment: &env
    PHOTOCOLLAGE_DATA_DIR: /data
    PHOTOCOLLAGE_DATABASE_URL: postgresql+psycopg://photocollage@postgres:5432/photocollage
    PHOTOCOLLAGE_BROKER_URL: redis://redis:6379/0
  volumes:
    - photocollage-data:/data

services:
  redis:
    image: redis:7-alpine
    # the broker's queues survive a restart (jobs are also in the database)
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_DB: photocollage
      POSTGRES_USER: photocollage
      POSTGRES_HOST_AUTH_METHOD: trust
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "photocollage"]
      interval: 5s
      retries: 10

  migrate:
    <<: *photocollage
    command: ["migrate"]
    restart: "no"
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *photocollage
    command: ["api", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *env
      PHOTOCOLLAGE_API_WORKERS: "2"  # uvicorn processes: one core each (bench/load_api.py)
    ports:
      - "8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy

  worker:
    <<: *photocollage
    command: ["worker", "--concurrency", "2"]
    # warm shutdown: running tasks finish (or go back to the queue) before the container stops
    stop_signal: SIGTERM
    stop_grace_period: 5m
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy

  cli:
    <<: *photocollage
    profiles: ["cli"]
    command: ["--help"]

volumes:
  photocollage-data:
  postgres-data:
  redis-data:
