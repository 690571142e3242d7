# Sourced by the GPU-host scripts (PY: the python, default python3): put the carried packages on
# PYTHONPATH and write $OUT/device.txt.
# .whl/site.tar.xz (benchmarks/gpu_pack.sh) is unpacked into SITE (default /tmp/site); loose .whl/*.whl are installed there.
PY=${PY:-python3}
SITE=${SITE:-/tmp/site}
mkdir -p "$SITE"
# The pack holds CPython 3.12 x86-64 builds: another python (this VM's venv) skips it.
if [ -f .whl/site.tar.xz ] && [ ! -e "$SITE/.unpacked" ] && $PY -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))'; then
  $PY -c "import sys, tarfile; tarfile.open('.whl/site.tar.xz').extractall(sys.argv[1], filter='fully_trusted')" "$SITE" \
    && touch "$SITE/.unpacked" || exit 1
fi
if compgen -G ".whl/*.whl" > /dev/null; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" .whl/*.whl || exit 1
fi
export PYTHONPATH=$SITE:$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1 HRCSIM_JAX_CACHE=${HRCSIM_JAX_CACHE:-/tmp/jaxcache}
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
{ nvidia-smi --query-gpu=name,memory.total --format=csv 2>/dev/null || echo "no nvidia-smi"; echo "cores $(nproc)"
  $PY -c "import jax, mujoco, ortools, pandas, pyarrow, scipy, hydra; from mujoco import mjx; import hrcsim.cli
print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__, 'ortools', ortools.__version__,
      'pandas', pandas.__version__, 'pyarrow', pyarrow.__version__, 'scipy', scipy.__version__)"
  git rev-parse HEAD 2>/dev/null; } > "$OUT/device.txt" 2>&1
cat "$OUT/device.txt"
