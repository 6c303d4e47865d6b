# intphys on a CUDA machine: `docker build -t intphys .` then
#   docker run --gpus all intphys                      (the test suite)
#   docker run --gpus all intphys python run.py scale=paper scenario=fluid_pour
# Pinned by exact tag (pin the digest too once you have pulled it: docker inspect --format
# '{{index .RepoDigests 0}}'). torch 2.14.1's wheels bring their own CUDA 13 runtime; the
# host needs an NVIDIA driver that supports CUDA 13.
FROM nvidia/cuda:12.8.1-cudnn-runtime-ubuntu22.04

ENV DEBIAN_FRONTEND=noninteractive PIP_NO_CACHE_DIR=1 INTPHYS_VENV=/opt/venv
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3.11 python3.11-venv python3.11-dev build-essential git make \
        libusb-1.0-0 libgomp1 libgl1 libegl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/* \
    && ln -sf /usr/bin/python3.11 /usr/local/bin/python3

WORKDIR /workspace/intphys
COPY pyproject.toml README.md ./
COPY intphys/__init__.py intphys/__init__.py
# Dependencies first (cached layer), then the code.
RUN python3 -m venv $INTPHYS_VENV && $INTPHYS_VENV/bin/pip install --upgrade pip \
    && $INTPHYS_VENV/bin/pip install -e ".[dev,launchers]"
COPY . .
RUN $INTPHYS_VENV/bin/pip install --no-deps -e . \
    && sha256sum pyproject.toml | cut -c1-16 > $INTPHYS_VENV/.intphys-deps
ENV PATH=$INTPHYS_VENV/bin:$PATH
# Genesis and Quadrants keep compiled kernels here; mount a volume to reuse them.
VOLUME ["/root/.cache"]
CMD ["make", "test", "VENV=/opt/venv"]
