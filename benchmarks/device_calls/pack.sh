# pack run dirs without checkpoints / caches into $OUT/$1.tgz
# Usage: bash benchmarks/device_calls/pack.sh NAME  ->  $OUT/NAME.tgz (runs/ without checkpoints or caches)
tar czf $OUT/$1.tgz --exclude=checkpoints --exclude=best --exclude=xla_cache runs 2>/dev/null
ls -la $OUT
