# One image for every Merit role: the server, the dashboard and the MuJoCo workers.
FROM python:3.11-slim

# MUJOCO_GL=egl renders offscreen on the CPU (`merit worker --render`): libegl1 alone has no
# driver, Mesa's EGL and DRI packages provide it. curl serves the compose health checks.
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri curl \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/merit
COPY pyproject.toml README.md ./
COPY app ./app
COPY migrations ./migrations
COPY sim_worker ./sim_worker
COPY dashboard ./dashboard
COPY benchmarks ./benchmarks
RUN pip install --no-cache-dir -e .

RUN useradd --create-home merit && chown -R merit /srv/merit
USER merit
EXPOSE 8000 8080
CMD ["merit", "serve", "--host", "0.0.0.0", "--port", "8000"]
