# A Dask cluster for `zbvideo batch` (see README.md). From this directory:
#   ZBVIDEO_DATA=/path/to/footage docker compose up -d --scale worker=4
#   docker compose run --rm batch jobs.toml
# Every container mounts the footage at /data, so the scheduler's workers see the
# same paths as the batch client that plans the job.
x-zbvideo: &zbvideo
  image: zbvideo:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  volumes:
    - ${ZBVIDEO_DATA:-./data}:/data

services:
  scheduler:
    <<: *zbvideo
    entrypoint: ["dask", "scheduler"]
    command: ["--host", "0.0.0.0", "--port", "8786"]
    # No ports are published: the workers and the batch client reach the scheduler inside
    # the compose network. A Dask scheduler runs whatever its clients submit, so never
    # publish 8786 on the host's interfaces without TLS. To watch the dashboard from this
    # host only, uncomment:
    # ports:
    #   - "127.0.0.1:8787:8787"

  worker:
    <<: *zbvideo
    depends_on:
      - scheduler
    # One task at a time per worker: each correction runs its own decode, remap and
    # encode threads. Scale with `--scale worker=N`.
    entrypoint: ["dask", "worker", "tcp://scheduler:8786"]
    command: ["--nthreads", "1", "--nworkers", "1"]

  batch:
    <<: *zbvideo
    depends_on:
      - scheduler
      - worker
    profiles: ["batch"]
    entrypoint: ["zbvideo", "batch", "--scheduler", "tcp://scheduler:8786"]
    command: ["jobs.toml"]
