#!/usr/bin/env bash
# Pack what a GPU host's image lacks into .whl/site.tar.xz, within the device
# tool's 64 MiB carry: the lock's cp312 x86-64 wheels, unpacked, stripped of what hrcsim never loads
# (tests, headers, MuJoCo's studio and MJX's test models, Arrow Flight/S3; PyOpenGL and imageio are
# not packed: rendering only), and xz-packed
# (128 MiB of wheels; the pack is about 52 MiB). statsmodels is left out: only
# `hrcsim report` needs it, so reports are built here from the Parquet that comes back.
# Run here, from the repository root, after `make setup` (antlr4 4.9.3 is an sdist: copied from .venv).
#   bash benchmarks/gpu_pack.sh        # then run(..., carry=[".whl"]) with: source benchmarks/gpu_env.sh
set -eu
PKGS=${PKGS:-"mujoco mujoco-mjx ortools protobuf absl-py immutabledict etils trimesh glfw hydra-core omegaconf
  hydra-joblib-launcher joblib filelock tqdm PyYAML pandas pyarrow"}
W=$(mktemp -d); S="$W/site"; mkdir -p "$S" .whl
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo /.whl/ >> .git/info/exclude
pins=()
for p in $PKGS; do
  pin=$(grep -i "^${p}==" requirements.lock || true)
  [ -n "$pin" ] || { echo "gpu_pack: $p is not in requirements.lock" >&2; exit 2; }
  pins+=("$pin")
done
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_24_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d "$W/wheels" "${pins[@]}" 2>&1 | grep -v "^WARNING" || true
for w in "$W"/wheels/*.whl; do (cd "$S" && unzip -q -o "$w"); done
( cd "$S"
  rm -rf mujoco/experimental mujoco/_render_filament* mujoco/mjx/test_data \
    pyarrow/include pyarrow/src pyarrow/libarrow_flight* pyarrow/libarrow_s3* pyarrow/_flight* pyarrow/_s3fs* \
    pyarrow/libarrow_python_flight* pyarrow/libarrow_python_parquet_encryption* pyarrow/_pyarrow_cpp_tests* \
    pyarrow/libarrow_python.so pyarrow/libarrow_python.so.*.*
  find . -name tests -type d -prune -exec rm -rf {} +
  find . \( -name '*.pyx' -o -name '*.pxd' -o -name '*.h' -o -name '*.cc' \) -delete )
SP=$(.venv/bin/python -c "import antlr4, os; print(os.path.dirname(os.path.dirname(antlr4.__file__)))")
cp -r "$SP/antlr4" "$SP/antlr4_python3_runtime-4.9.3.dist-info" "$S"
find "$S" -name __pycache__ -type d -prune -exec rm -rf {} +
tar -cf - -C "$S" . | xz -9 -T2 > .whl/site.tar.xz  # the packages at the archive's top: unpacked into SITE
rm -rf "$W" .whl/antlr.tgz
ls -la .whl
