# Photocollage for users with Docker. The web service (api, worker, migrate) joins this
# file with the service issue; today the image runs the command-line engine.
#   docker compose run --rm photocollage index /data/photos --store /data/store
#   docker compose run --rm photocollage make /data/target.jpg --library /data/store -o /data/out.png
services:
  photocollage:
    build: .
    image: photocollage:latest
    volumes:
      - ./data:/data
    command: ["demo", "--data-dir", "/data"]
  redis:
    image: redis:7-alpine
    command: ["redis-server", "--save", "", "--appendonly", "no"]
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_DB: photocollage
      POSTGRES_HOST_AUTH_METHOD: trust
    volumes:
      - pgdata:/var/lib/postgresql/data
volumes:
  pgdata:
