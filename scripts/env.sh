# Sourced by the scripts: build environment shared by tests, benches and the main job.
# Debian ships a static libipopt.a next to the shared one; ipopt-sys links statically
# (and fails) when it sees it, so a project-local pkg-config file forces dynamic linking.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PKG_CONFIG_PATH="$ROOT/scripts/pkgconfig${PKG_CONFIG_PATH:+:$PKG_CONFIG_PATH}"
