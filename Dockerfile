# One image for every service of docker-compose.yml: the API (ipwec serve), the Dask
# scheduler and the Dask workers. Build: docker build -t ipwec .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY model model
COPY server server
COPY frontend frontend
# a regular (non-editable) install with the 3D view and Dask: the dashboard's files go to
# <prefix>/share/ipwec/frontend (pyproject's data-files), where the server finds them
RUN pip install '.[dask,view3d]' \
    # compile the simulator once at build time (numba caches it beside the sources)
    && cd / && python -c "import model; model.simulate('system', model.default_params('system'), \
tau_swing=[0.0] * 100, tau_gen=[0.0] * 100, dt=1e-3)"

# the data dir (trials, jobs, results); docker-compose.yml mounts a named volume here
ENV IPWEC_DATA_DIR=/data
VOLUME ["/data"]
EXPOSE 8000 8080 8786

# binds to all interfaces here, inside the container only; outside, ipwec serve keeps
# its default of 127.0.0.1
ENV IPWEC_HOST=0.0.0.0
CMD ["ipwec", "serve"]
