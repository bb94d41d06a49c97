"""The report's GIF: the whole mission replayed (stick figure, workpiece, the tool path so far
coloured by task). No ROS here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .cell import Cell, Solid, draw_cell_3d, draw_solid_3d, setup_3d, workpiece_on_tool
from .context import IDLE_COLOUR, PlotContext, task_pieces

GIF_FRAMES = 100
GIF_SECONDS = 8.0  # playing time of the animation


def write_animation(ctx: PlotContext, path: Path, frames: int = GIF_FRAMES) -> None:
    """Render the mission at `frames` joint states evenly spaced over it, each shown for its
    share of the mission's sim time: the static cell is drawn once and the tool path grows on
    it (each frame adds the stretch since the one before), each frame draws the moving artists
    over that (blitting) and Pillow its title, then writes the GIF. The same bag gives the
    same GIF on any machine."""
    from matplotlib.colors import to_rgb
    from matplotlib.font_manager import FontProperties, findfont
    from PIL import Image, ImageDraw, ImageFont

    run, cell = ctx.run, Cell.from_params(ctx.params)
    chosen = np.unique(np.linspace(0, len(run.ticks) - 1, frames).round().astype(int))
    xyz = ctx.tool
    lo, hi = cell.bounds(xyz, *[ctx.arm(i) for i in chosen[:: max(1, len(chosen) // 20)]])
    fig = Figure(figsize=(5.0, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.04, 0.93, 0.88), projection="3d", computed_zorder=False)
    draw_cell_3d(ax, cell, workpiece=False)
    setup_3d(ax, lo, hi, zoom=0.95)
    ax.tick_params(labelsize=6)
    payload = ctx.params.payload
    piece = draw_solid_3d(ax, Solid("workpiece", cell.workpiece.faces, "tab:green", 0.9), animated=True)
    (arm,) = ax.plot([], [], [], "-o", color="0.15", lw=2.5, ms=3, mfc="white", animated=True)
    pieces = task_pieces(ctx)
    traces = {name: ax.plot([], [], [], color=ctx.colours.get(name, IDLE_COLOUR), lw=1.8, animated=True)[0]
              for name in dict.fromkeys(n for n, _ in pieces)}
    drawn = dict.fromkeys(traces, 0)  # how many samples of each task's path the trail holds
    # the title by Pillow, in matplotlib's font at 10 pt, centred where fig.text(0.5, 0.965) centres it: one
    # text a frame, every one different, which would cost matplotlib's text layout most of the frame
    font = ImageFont.truetype(findfont(FontProperties(size=10)), size=10 * fig.dpi / 72)
    title_at = (0.5 * fig.bbox.width, (1 - 0.965) * fig.bbox.height)
    canvas.draw()
    trail = canvas.copy_from_bbox(fig.bbox)  # the cell and the tool path so far
    images, shown = [], []
    for i in chosen:
        tick = int(run.ticks[i])
        canvas.restore_region(trail)
        for name, line in traces.items():
            sel = np.concatenate([s[s <= i] for n, s in pieces if n == name] or [np.zeros(0, int)])[::4]
            if len(sel) > drawn[name]:  # from the last sample drawn on: the path stays joined
                line.set_data_3d(*xyz[sel[max(drawn[name] - 1, 0):]].T)
                ax.draw_artist(line)
                drawn[name] = len(sel)
        trail = canvas.copy_from_bbox(fig.bbox)
        T = ctx.frames[i, -1]
        piece.set_verts(workpiece_on_tool(T, payload) if ctx.holding(tick) else cell.workpiece.faces)
        piece.do_3d_projection()
        ax.draw_artist(piece)
        arm.set_data_3d(*ctx.arm(i).T)
        ax.draw_artist(arm)
        image = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        k = ctx.task_index[i]
        colour = ctx.colours.get(ctx.tasks[k].name, "black") if k >= 0 else "black"
        ImageDraw.Draw(image).text(title_at, f"t = {tick * run.dt:5.2f} s    {ctx.tasks[k].title if k >= 0 else ''}",
                                   fill=tuple(round(255 * c) for c in to_rgb(colour)), font=font, anchor="mm")
        images.append(image)
        shown.append(tick)
    # one palette for every frame (from the last one and swatches of the task colours), no
    # dithering: Pillow then stores only what changed from frame to frame
    swatches = np.vstack([np.full((8, images[-1].width, 3), np.round(255 * np.array(to_rgb(c))), np.uint8)
                          for c in ctx.colours.values()] or [np.zeros((0, images[-1].width, 3), np.uint8)])
    palette = Image.fromarray(np.vstack([np.asarray(images[-1]), swatches])).quantize(96)
    frames_p = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    span = max(shown[-1] - shown[0], 1)
    duration = [max(20, round(1000 * GIF_SECONDS * (b - a) / span)) for a, b in zip(shown, shown[1:], strict=False)]
    duration.append(1500)  # rest on the final pose before the loop starts over
    frames_p[0].save(path, save_all=True, append_images=frames_p[1:], duration=duration, loop=0, optimize=False)
