# Lux Aurumque images, built FROM scratch: no base image is pulled, so this
# builds on a machine with no registry. The build context is the staging
# folder deploy/build-images.sh makes (static binaries + an empty data dir).
#
#   docker build --target coordinator -t lux-coordinator  <context>
#   docker build --target worker      -t lux-worker       <context>

FROM scratch AS coordinator
COPY lux /lux
# The data directory belongs to the unprivileged user, so a fresh named
# volume mounted here starts with that owner.
COPY --chown=10001:10001 data/ /data/
USER 10001:10001
ENV LUX_LISTEN=0.0.0.0:7878 \
    LUX_DATA=/data \
    LUX_LOG=info
EXPOSE 7878
VOLUME ["/data"]
HEALTHCHECK --interval=5s --timeout=3s --start-period=5s --retries=3 \
    CMD ["/lux", "health", "--coordinator", "http://127.0.0.1:7878"]
ENTRYPOINT ["/lux", "serve"]

FROM scratch AS worker
COPY lux-worker /lux-worker
USER 10001:10001
ENV LUX_LOG=info
ENTRYPOINT ["/lux-worker"]
