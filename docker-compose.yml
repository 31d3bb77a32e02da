# The ipwec stack: docker compose up -d --build
#   api        the dashboard, the REST API (port 8000) and the viser 3D view (8080)
#   scheduler  the Dask scheduler the API's jobs send their tasks to (8786)
#   worker     Dask workers; add more with: docker compose up -d --scale worker=4
# Settings are IPWEC_* environment variables (see the README); a .env file beside this one
# can set IPWEC_API_TOKEN and IPWEC_PUBLISH.
name: ipwec

x-image: &image  # one image for all three services, built from the Dockerfile here
  image: ipwec:latest
  build: .

services:
  scheduler:
    <<: *image
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    ports:
      - "${IPWEC_PUBLISH:-127.0.0.1}:8786:8786"
      - "${IPWEC_PUBLISH:-127.0.0.1}:8787:8787"
    healthcheck:
      test: ["CMD", "python", "-c",
             "import socket; socket.create_connection(('127.0.0.1', 8786), 3)"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

  worker:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1",
              "--nthreads", "1", "--memory-limit", "0", "--no-dashboard"]
    depends_on:
      scheduler:
        condition: service_healthy
    restart: unless-stopped

  api:
    <<: *image
    command: ["ipwec", "serve"]
    environment:
      IPWEC_HOST: "0.0.0.0"
      IPWEC_PORT: "8000"
      IPWEC_DATA_DIR: /data
      IPWEC_DASK_SCHEDULER: tcp://scheduler:8786
      IPWEC_API_TOKEN: "${IPWEC_API_TOKEN:-}"
      IPWEC_WORKERS: "4"
      IPWEC_VIEW3D_PORT: "8080"
    volumes:
      - ipwec-data:/data
    ports:
      - "${IPWEC_PUBLISH:-127.0.0.1}:8000:8000"
      - "${IPWEC_PUBLISH:-127.0.0.1}:8080:8080"
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import os, urllib.request as u; u.urlopen(u.Request('http://127.0.0.1:8000/api/health', headers={'Authorization': 'Bearer ' + os.environ.get('IPWEC_API_TOKEN', '')}), timeout=5)"]
      interval: 15s
      timeout: 10s
      start_period: 60s
      retries: 5
    restart: unless-stopped

volumes:
  ipwec-data:
