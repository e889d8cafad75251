"""The live session, above adapters/: what keeps every groom's shells and maps
in step while Blender runs. session holds this session's grooms (the hrir
MapBuilder, the shells and the last plan of each, the view the maps follow);
online refits or restores a groom, plans the effects and remakes its maps into
its images (map_images); handlers calls it after a depsgraph update, before a
frame or a render and on load; viewport makes the maps follow a 3D view's
camera; maps_job and background_update make those maps off the UI thread;
ownership keeps each hair object's generated shells its own through copies,
pastes and hand deletions; worker is the long operators' worker thread and
modal timer. It reads hrir/ and adapters/, never jobs/ or the operators."""
