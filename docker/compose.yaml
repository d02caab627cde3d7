# docker compose -f docker/compose.yaml up --build
# Two recoil replicas behind nginx (gRPC over h2c, round robin per stream); MoCap from
# ../../shared/mocap (or set MOCAP_DIR). Each replica builds its own sample database on first
# start into its volume.
services:
  recoil-1: &recoil
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: recoil:latest
    volumes:
      - ${MOCAP_DIR:-../../shared/mocap}:/data/mocap:ro
      - recoil-1-db:/data
    environment:
      RECOIL_LIMITS__MAX_SESSIONS: "4096"
      RECOIL_SERVER__SHUTDOWN_GRACE: "5"
    stop_grace_period: 10s
    restart: unless-stopped
  recoil-2:
    <<: *recoil
    volumes:
      - ${MOCAP_DIR:-../../shared/mocap}:/data/mocap:ro
      - recoil-2-db:/data
  lb:
    image: nginx:1.27-alpine
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "127.0.0.1:50051:50051"
    depends_on: [recoil-1, recoil-2]

volumes:
  recoil-1-db:
  recoil-2-db:
