# Sourced by the GPU scripts: where mujoco is missing from $PYTHON (default python3; the
# device image), install the carried wheels (.whl/, from ../shared/tools/device-wheels.sh)
# into /tmp/site; put the repository (and the wheels) on PYTHONPATH, make Python's output
# unbuffered, and keep compiled programs in a persistent JAX cache: in /tmp while the
# machine is held, and across machines where JAX_CACHE names a carried folder (carry it;
# tar it back from $OUT). On a 2-core CPU the lab's A1 evaluation's first 5 steps took
# 92 s compiling, 24 s from the cache (2.5 MB).
if ! ${PYTHON:-python3} -c "import mujoco" 2>/dev/null; then
  ${PYTHON:-python3} -m pip install -q --no-index --no-deps --no-compile --target /tmp/site \
    .whl/*.whl
  export PYTHONPATH=/tmp/site:$PWD
else
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
export PYTHONUNBUFFERED=1
export JAX_COMPILATION_CACHE_DIR=${JAX_CACHE:-/tmp/jax_cache}
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=2
