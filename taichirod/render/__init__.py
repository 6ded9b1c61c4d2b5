"""`taichirod render OUT`: offscreen pyvista pictures of a run, from its output folder alone.

The rod is drawn as a tube around the centreline stored in the VTU frames,
coloured by one field:

    twist     -> point data `twist_density` (ω)
    tension   -> point data `tension`
    curvature -> point data `curvature`
    speed     -> |`velocity`|

The colour bar names the field and its unit: model units (rad/length unit,
...), or for a scene with a [physical] section SI units with a prefix
(twist density in rad/nm, tension in pN, ...), whose frames are labelled
with the physical time (t = 2.5 µs) instead of the model time.

What stays fixed over the whole run, so frames can be compared and a movie
does not flicker:
  * the colour range (min..max of the field over every frame; a signed field
    (twist, tension) whose negative and positive parts both reach 2% of its
    peak gets a symmetric range -M..M and a diverging map, else viridis),
  * the camera (framing the bounding box of every frame, grown by the tube
    radius; a fixed oblique, top or side view); `--camera follow` fits each
    frame to its own rod instead (a rod that shrinks into a tangle, like the
    plasmid, then fills the picture to the end),
  * the tube radius: `--radius`, else the filament radius `contact.radius`
    from OUT/scene.toml when that scene has a [contact] section with
    `enabled = true` ("auto" = 2.5 edge lengths at t = 0, as the scene
    resolves it), else 1% of the diagonal of the bounding box of all frames.

A closed rod's tube is one welded ring of rings (`closed_tube`): no seam at
node 0, where the rod closes. An open rod's tube is capped at both ends.

Outputs (defaults inside OUT): a movie (`--movie [FILE.mp4|FILE.gif]`, mp4
through imageio-ffmpeg/libx264, gif through imageio's pillow plugin), a
single frame (`--frame K` -> OUT/frame_KKKKK.png) and a panel of snapshots
at chosen times, the nearest frame to each (`--panel t1,t2,...` ->
OUT/panel.png, each panel labelled "t = ..."), like the paper's Figs. 4, 5
and 8; one warning line on stderr names the frame times used when two
requested times fall on the same frame or one has no frame within half a
frame interval. With none of these options a movie OUT/movie.mp4 is written.
`--output FILE.png` names the frame's or the panel's file. An existing
output file is refused (exit code 2, nothing written) unless `--force`, as
`taichirod run` refuses an existing output folder; files are written under
a temporary name and renamed, so a reader never sees half a file.

Progress bars on stderr (`--quiet` turns them off) end at 100% and stay. The
movie's bar is shown from its start; reading the frames (every one is read:
the camera and the colour range span the whole run) and a panel's snapshots
get a bar only once they have taken BAR_DELAY seconds, so a single frame or
a panel of a short run prints none.

Rendering is deterministic: no multisampling / FXAA / depth peeling, and one
fixed theme (not pyvista's global theme), so the same frame rendered twice
gives identical pixels (the tests check it).

Nothing here imports pyvista or imageio at module import time, so
`taichirod --help` stays fast. The rooms: `style` (the run-wide settings: colour
range, radius, camera bounds, units), `draw` (pyvista: the tube, the offscreen
renderer), `products` (frame, panel and movie files); the folder is read by
`taichirod.results` and the `render` command is `taichirod.cli.render`.
"""

from __future__ import annotations

from ..results import FIELDS, Frame, Run, load_run, read_frame  # noqa: F401 - the folder reader, re-exported
from .draw import RodRenderer, closed_tube, rod_tube
from .products import (_load_all, _progress, check_panel_times, frame_index, movie_requirements, nearest_frames,
                       panel_interval, panel_time_range, panel_warning, parse_size, parse_times, refuse_existing_file,
                       render_frame, render_movie, render_panel)
from .style import (CAMERAS, DEFAULT_PANEL_SIZE, DEFAULT_SIZE, MODEL_UNITS, RADIUS_FRACTION, SI_UNITS, VIEWS, Style,
                    colorbar_title, contact_radius, field_display, frame_bounds, run_style, scale_bar, scene_units, si_prefix,
                    time_label)

__all__ = ["CAMERAS", "DEFAULT_PANEL_SIZE", "DEFAULT_SIZE", "FIELDS", "Frame", "MODEL_UNITS", "RADIUS_FRACTION",
           "RodRenderer", "Run", "SI_UNITS", "Style", "VIEWS", "check_panel_times", "closed_tube", "colorbar_title",
           "contact_radius", "field_display", "frame_bounds", "frame_index", "load_run", "movie_requirements",
           "nearest_frames", "panel_interval", "panel_time_range", "panel_warning", "parse_size", "parse_times",
           "read_frame", "refuse_existing_file", "render_frame", "render_movie", "render_panel", "rod_tube",
           "run_style", "scale_bar", "scene_units", "si_prefix", "time_label"]
