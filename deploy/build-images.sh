#!/usr/bin/env bash
# Builds static binaries of `lux` and `lux-worker` and the images
# lux-coordinator:TAG and lux-worker:TAG FROM scratch (no registry needed).
#
#   deploy/build-images.sh [TAG]        (default TAG: the crate version)
set -euo pipefail
cd "$(dirname "$0")/.."

target=x86_64-unknown-linux-gnu
tag=${1:-$(awk -F'"' '/^version = /{ print $2; exit }' Cargo.toml)}

echo "== static binaries ($target, crt-static)"
# --target keeps these flags off build scripts and proc macros, which must stay dynamic.
RUSTFLAGS="-C target-feature=+crt-static" cargo build --release --locked --target "$target" \
  -p lux-coordinator --bin lux -p lux-worker --bin lux-worker

bin=target/$target/release
for b in lux lux-worker; do
  # ldd says "statically linked" (or "not a dynamic executable") for static-pie binaries.
  linkage=$(ldd "$bin/$b" 2>&1 || true)
  case "$linkage" in
    *"statically linked"* | *"not a dynamic executable"*) echo "$b: statically linked" ;;
    *)
      echo "$b is dynamically linked; a FROM scratch image cannot run it:" >&2
      echo "$linkage" >&2
      exit 1
      ;;
  esac
done

echo "== images lux-coordinator:$tag, lux-worker:$tag"
context=$(mktemp -d)
trap 'rm -rf "$context"' EXIT
cp "$bin/lux" "$bin/lux-worker" deploy/Dockerfile "$context/"
mkdir "$context/data"
# The engine here has no buildx; the classic builder handles FROM scratch and --target.
export DOCKER_BUILDKIT=0
docker build --quiet --target coordinator -t "lux-coordinator:$tag" -t lux-coordinator:latest "$context"
docker build --quiet --target worker -t "lux-worker:$tag" -t lux-worker:latest "$context"
docker image ls --format '{{.Repository}}:{{.Tag}} {{.Size}}' | grep -E '^lux-(coordinator|worker):' | sort
