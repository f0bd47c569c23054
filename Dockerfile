# roadtest as a container image (the README's Kubernetes recipe): the release binary, which
# carries its towns, protocols, vehicle and bundled policies, plus ONNX Runtime's shared
# library from the PyPI wheel for `--engine onnxruntime` (tract, built in, needs nothing).
#   docker build -t roadtest . && docker run --rm roadtest evaluate --protocol recovery
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked && strip target/release/roadtest

FROM python:3.12-slim-bookworm AS ort
RUN pip download onnxruntime==1.31.1 --no-deps --only-binary=:all: -d /ort \
 && python -c "import glob, zipfile; z = zipfile.ZipFile(glob.glob('/ort/*.whl')[0]); open('/ort/libonnxruntime.so.1.31.1', 'wb').write(z.read('onnxruntime/capi/libonnxruntime.so.1.31.1'))"

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends libstdc++6 \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/roadtest /usr/local/bin/roadtest
COPY --from=ort /ort/libonnxruntime.so.1.31.1 /opt/onnxruntime/
ENV ORT_DYLIB_PATH=/opt/onnxruntime/libonnxruntime.so.1.31.1 \
    XDG_CACHE_HOME=/tmp/roadtest-cache
WORKDIR /work
ENTRYPOINT ["roadtest"]
