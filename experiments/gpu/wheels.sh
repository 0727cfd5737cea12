# Sourced by the GPU scripts: where mujoco is missing (the device image), install the
# carried wheels (.whl/, from ../shared/tools/device-wheels.sh) into /tmp/site; put the
# repository (and the wheels) on PYTHONPATH and make Python's output unbuffered.
if ! python3 -c "import mujoco" 2>/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl
  export PYTHONPATH=/tmp/site:$PWD
else
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
export PYTHONUNBUFFERED=1
