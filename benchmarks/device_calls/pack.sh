# pack run dirs without checkpoints / caches into $OUT/$1.tgz
# Usage: bash benchmarks/device_calls/pack.sh NAME  ->  $OUT/NAME.tgz (runs/ without checkpoints, caches (the trained groups' gcache, nbcache) or HDF5 data)
tar czf $OUT/$1.tgz --exclude=checkpoints --exclude=best --exclude=xla_cache --exclude=plugins --exclude=gcache --exclude=nbcache --exclude="*.hdf5" runs 2>/dev/null
ls -la $OUT
