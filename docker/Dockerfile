# recoil server image. Build from the repository root:
#   docker build -f docker/Dockerfile -t recoil .
# The MoCap captures are not in the image (their licences): mount them at /data/mocap; the
# sample database is built on first start into /data/recoil.db (a volume keeps it).

FROM rust:1.95-bookworm AS build
WORKDIR /src
# protoc comes from the protoc-bin-vendored crate (build.rs); no apt step needed.
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto proto
COPY config config
COPY migrations migrations
COPY src src
COPY benches benches
# The `dist` profile: whole-program optimization (Cargo.toml; the engine's threads 10-20 % less
# CPU). It builds in ~9 min on 2 cores and needs more memory than `release` to link.
RUN cargo build --profile dist --locked --bin recoil

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home /data recoil && mkdir -p /data && chown recoil /data
COPY --from=build /src/target/dist/recoil /usr/local/bin/recoil
USER recoil
WORKDIR /data
ENV RECOIL_SERVER__LISTEN=0.0.0.0:50051 \
    RECOIL_DATA__DATABASE=/data/recoil.db \
    RECOIL_DATA__MOCAP_DIR=/data/mocap
EXPOSE 50051
# gRPC and HTTP share the port; /healthz answers plain HTTP/1.1.
HEALTHCHECK --interval=10s --timeout=3s --start-period=120s \
  CMD ["/bin/sh", "-c", "exec 3<>/dev/tcp/127.0.0.1/50051 && printf 'GET /healthz HTTP/1.1\\r\\nHost: x\\r\\nConnection: close\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/recoil"]
CMD ["serve"]
