# The tgpo image: the three release binaries and the assets on a Debian base.
#
#   deploy/build-images.sh          builds the base (if missing), the binaries and this image
#
# BASE: a base made here from Debian's packages (deploy/base-image.sh: debootstrap, then
# `docker import`) where no registry can be reached; `debian:bookworm-slim` where one can.
# The build context is the folder build-images.sh stages (bin/, assets/, deploy/).
ARG BASE=tgpo-base:bookworm
FROM ${BASE}
COPY bin/ /usr/local/bin/
COPY assets/ /opt/tgpo/assets/
COPY deploy/ /opt/tgpo/deploy/
WORKDIR /opt/tgpo
ENV RUST_LOG=info
# No entrypoint: the compose file names the program (replay, learner, actor) and runs it
# under docker's init (signals forwarded, zombies reaped).
CMD ["learner", "--help"]
