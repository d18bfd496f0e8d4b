# dualgrasp-lb: HAProxy from the base distribution's own package, with the stack's
# configuration (haproxy.cfg). Built by scripts/docker-build.sh on the same base as the
# service image; where a registry exists, the official `haproxy` image with this
# configuration mounted serves as well (DUALGRASP_LB_IMAGE).
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
RUN set -eu; \
    export DEBIAN_FRONTEND=noninteractive; \
    apt-get update -qq; \
    apt-get install -y -qq --no-install-recommends haproxy >/dev/null; \
    rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb /usr/share/doc/* /usr/share/man/*; \
    haproxy -v | head -n 1
COPY haproxy.cfg /etc/haproxy/haproxy.cfg
COPY errors/ /etc/haproxy/errors/
# The check that the configuration parses happens at build time, not at deploy time.
RUN haproxy -c -q -f /etc/haproxy/haproxy.cfg || { haproxy -c -f /etc/haproxy/haproxy.cfg; exit 1; }
USER haproxy
EXPOSE 8080
# Last, so the layers above stay cached between builds with different ids.
ARG BUILD_ID=
LABEL dualgrasp.build-id=${BUILD_ID}
# -db: foreground, logs on stdout; -W: master-worker, so SIGUSR2 reloads; SIGTERM stops.
CMD ["haproxy", "-W", "-db", "-f", "/etc/haproxy/haproxy.cfg"]
