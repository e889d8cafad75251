"""The batch side, above live/: work that runs without an artist, from
`python -m satf_hair` or `blender -b`. batch renders a .blend's frames through
the pipeline and bakes a DB ahead of renders; farm spreads a render over Dask
workers, sending them farm_task by value (a worker imports neither bpy nor
this package; its kept renderer runs `python -m satf_hair farm-renderer`);
demo is `make demo`, a real groom through the whole pipeline beside EEVEE's
and Cycles' own hair. It reads hrir/, adapters/ and live/, never the operators;
the package's __main__ reads it."""
