FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY backend ./backend
COPY worker ./worker
COPY frontend ./frontend
RUN pip install --no-cache-dir -e .
VOLUME /data
ENV PHOTOCOLLAGE_DATA_DIR=/data
EXPOSE 8000
ENTRYPOINT ["photocollage"]
CMD ["serve", "--host", "0.0.0.0"]
