# The project's image: the `gcs` and `vehicle-sim` commands, with the missions.
# Used by docker-compose.yml for the agents, the vehicle simulators and the operator.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY gcs ./gcs
COPY vehicle_sim ./vehicle_sim
RUN pip install --no-cache-dir . && useradd --create-home --uid 1000 gcs
COPY missions ./missions
RUN mkdir -p /out /scene && chown gcs:gcs /out /scene

USER gcs
CMD ["gcs", "--help"]
