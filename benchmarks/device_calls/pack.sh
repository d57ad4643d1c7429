# pack run dirs without checkpoints / caches into $OUT/$1.tgz
# Usage: bash benchmarks/device_calls/pack.sh NAME  ->  $OUT/NAME.tgz (runs/ without checkpoints, caches (the trained groups' gcache, nbcache) or HDF5 data)
# TRACES=N also copies the N newest jax.profiler traces (*.trace.json.gz, each under 15 MiB: the tgz leaves
# them out) to $OUT, named by their path with _ for / (what comes back is at most 8 files of 16 MiB each)
tar czf $OUT/$1.tgz --exclude=checkpoints --exclude=best --exclude=xla_cache --exclude=plugins --exclude=gcache --exclude=nbcache --exclude="*.hdf5" runs 2>/dev/null
if [ "${TRACES:-0}" -gt 0 ]; then
  find runs -name "*.trace.json.gz" -size -15M -printf "%T@ %p\n" 2>/dev/null | sort -rn | head -n "$TRACES" \
    | cut -d' ' -f2- | while read -r f; do cp "$f" "$OUT/$(echo "$f" | tr '/' '_')"; done
fi
ls -la $OUT
