# Merit at scale: PostgreSQL, two server processes, the dashboard and two MuJoCo workers.
# `docker compose up --build` starts it all; the dashboard is then at http://localhost:8080 and
# the API docs at http://localhost:8000/docs. Set MERIT_TOKEN in the environment (or an .env
# file) to require a bearer token on every endpoint but /v1/health; unset, it reaches the
# containers as "" which every Merit command reads as "no token".
name: merit

# Every Merit service names the same image and can build it, so none has to be pulled from a
# registry (it is not in one); the build cache makes the second and later builds free.
x-merit: &merit
  image: merit:latest
  build: .
  environment:
    MERIT_TOKEN: ${MERIT_TOKEN:-}

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: merit
      POSTGRES_PASSWORD: merit
      POSTGRES_DB: merit
    volumes:
      - merit-pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U merit -d merit"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  server:
    <<: *merit
    # Two uvicorn worker processes on one PostgreSQL: asks are serialised per study across
    # processes, so no trial is handed out twice.
    command: >
      merit serve --host 0.0.0.0 --port 8000 --workers 2
      --db postgresql+psycopg://merit:merit@db:5432/merit
    ports:
      - "8000:8000"
    depends_on:
      db:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/v1/health"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  dashboard:
    <<: *merit
    command: merit dashboard --host 0.0.0.0 --port 8080 --server http://server:8000 --study pd
    ports:
      - "8080:8080"
    depends_on:
      server:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/"]
      interval: 10s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  worker-1:
    <<: *merit
    command: merit worker pd --server http://server:8000 --study pd --episodes 130 --seed 1 --name worker-1
    depends_on:
      server:
        condition: service_healthy
    restart: on-failure

  worker-2:
    <<: *merit
    command: merit worker pd --server http://server:8000 --study pd --episodes 130 --seed 2 --name worker-2
    depends_on:
      server:
        condition: service_healthy
    restart: on-failure

volumes:
  merit-pgdata:
