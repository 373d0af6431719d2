# `tumbler serve` on CPU: the simulated Go1, its TumblerNet policies and the browser UI.
#
#   docker build -t tumbler .
#   docker run --rm -p 8080:8080 tumbler          # then open http://localhost:8080
#
# The Rerun recording goes to /app/runs/serve.rrd inside the container; mount a volume there
# (-v "$PWD/runs:/app/runs") to keep it.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    GIT_PYTHON_REFRESH=quiet

# torch first, from the CPU index: on Linux x86_64 PyPI's torch 2.13.0 is a multi-GB CUDA build.
# The project pins torch==2.13.0, which this CPU wheel (2.13.0+cpu) already satisfies.
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

RUN useradd --create-home --uid 1000 tumbler
WORKDIR /app
COPY pyproject.toml README.md ./
COPY tumbler_app ./tumbler_app
RUN pip install . && chown tumbler /app
COPY --chown=tumbler checkpoints ./checkpoints

USER tumbler
EXPOSE 8080
# Inside a container the port mapping reaches only servers listening on all interfaces.
CMD ["tumbler", "serve", "--host", "0.0.0.0", "--port", "8080"]
