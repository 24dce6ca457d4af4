# Sourced by the build scripts from the tree's top: with ccache installed, compile through it,
# with paths taken relative to the tree, so that a fresh clone (each CI run) reuses the objects
# an earlier one compiled on this machine. Sets ccache_args for the cmake configure line.
ccache_args=()
if command -v ccache >/dev/null; then
  ccache_args=(-DCMAKE_C_COMPILER_LAUNCHER=ccache -DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
  export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1 CCACHE_MAXSIZE=${CCACHE_MAXSIZE:-8G}
fi
