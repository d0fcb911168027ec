"""docs/molecule.png (issue 27): a molecule built by Molecular Nodes, rendered by the WHITTED_GL engine at its
defaults beside Cycles.

The molecule is caffeine: the ideal coordinates of the wwPDB Chemical Component Dictionary's entry CFF (24
atoms, hydrogens included), as biotite ships it (``biotite.structure.info.residue``; offline), written to a
temporary SDF and loaded by MN as a file. MN's own template (its three suns, its world), its spheres style as
a point cloud (``sphere="Point"``, so that the atoms keep their colours: docs/blender.md, Molecular Nodes),
the camera from MN's "front" viewpoint. Cycles: CPU, CYCLES_SAMPLES samples, light paths matched to Whitted
transport as the tests match them (tests/addon/blender_util.py ``use_cycles_whitted``, max depth 1: no
diffuse bounces), no denoising. Both images are saved by Blender through the scene's view transform, then
put side by side with a caption strip.

Needs molecularnodes 520.2.0 with bpy 5.2 (docs/blender.md says how to install them); from the checkout:

    PYTHONPATH=. ENV/bin/python blend_scenes/molecule_figure.py [OUT.png]

Not a test (pytest collects test_*.py only); it asserts nothing.
"""

import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np
from PIL import Image, ImageDraw, ImageFont

ROOT = Path(__file__).resolve().parents[1]
FIGURE = ROOT / "docs" / "molecule.png"
RESOLUTION = (320, 240)
CYCLES_SAMPLES = 128
COMPONENT = "CFF"   # caffeine in the wwPDB Chemical Component Dictionary
CAPTION_HEIGHT = 58
LABEL_HEIGHT = 20


def write_component_sdf(path: Path) -> int:
    """The component's ideal coordinates (with its bonds) as an SDF; its atom count."""
    import biotite.structure.info as info
    import biotite.structure.io.mol as mol

    atoms = info.residue(COMPONENT)
    sdf = mol.SDFile()
    mol.set_structure(sdf, atoms)
    sdf.write(str(path))
    return atoms.array_length()


def molecule_scene(sdf: Path):
    """MN's template with the molecule as spheres (a point cloud), framed from the front."""
    import molecularnodes as mn

    canvas = mn.Canvas(engine="CYCLES", resolution=RESOLUTION)
    molecule = mn.Molecule.load(str(sdf))
    molecule.add_style("spheres", sphere="Point")
    canvas.look_at(molecule, viewpoint="front", margin=0.08)
    return canvas.scene


def use_cycles(scene) -> None:
    sys.path.insert(0, str(ROOT / "tests" / "addon"))
    import blender_util
    blender_util.use_cycles_whitted(scene, max_depth=1, samples=CYCLES_SAMPLES)


def render_to(scene, path: Path) -> float:
    """Render with the scene's engine and save the result as an 8-bit PNG; the render's wall time (s)."""
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.color_depth = "8"
    scene.render.filepath = str(path)
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - start


def font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:   # Pillow < 10.1: the bitmap font only
        return ImageFont.load_default()


def compose(left: Path, right: Path, labels: tuple[str, str], caption: str, out: Path) -> None:
    """The two renders side by side, each labelled above, a caption strip below."""
    images = [Image.open(p).convert("RGB") for p in (left, right)]
    width, height = images[0].size
    figure = Image.new("RGB", (2 * width, LABEL_HEIGHT + height + CAPTION_HEIGHT), "white")
    draw = ImageDraw.Draw(figure)
    for index, (image, label) in enumerate(zip(images, labels)):
        figure.paste(image, (index * width, LABEL_HEIGHT))
        draw.text((index * width + 6, 3), label, fill="black", font=font(13))
    draw.multiline_text((6, LABEL_HEIGHT + height + 5), caption, fill="black", font=font(12), spacing=3)
    figure.save(out, optimize=True)


def main(out: Path = FIGURE) -> None:
    import addon
    if not hasattr(bpy.types.Scene, "whitted_gl"):
        addon.register()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        count = write_component_sdf(folder / "caffeine.sdf")
        scene = molecule_scene(folder / "caffeine.sdf")
        scene.render.engine = "WHITTED_GL"
        ours = render_to(scene, folder / "whitted.png")
        use_cycles(scene)
        cycles = render_to(scene, folder / "cycles.png")
        labels = ("Whitted GL (its defaults)", f"Cycles ({CYCLES_SAMPLES} samples, direct light)")
        caption = (f"Caffeine (wwPDB CCD {COMPONENT}, ideal coordinates, {count} atoms) by Molecular Nodes "
                   f"520.2.0:\nits spheres style and template, {RESOLUTION[0]}x{RESOLUTION[1]}. Whitted GL takes "
                   "MN's Ambient Occlusion\nnode as 1 (lighter between atoms). Made by "
                   "blend_scenes/molecule_figure.py.")
        compose(folder / "whitted.png", folder / "cycles.png", labels, caption, out)
        means = [np.asarray(Image.open(folder / name)).mean() for name in ("whitted.png", "cycles.png")]
    print(f"{out}: Whitted GL {ours:.1f} s, Cycles {cycles:.1f} s (wall, renders only); "
          f"mean 8-bit value {means[0]:.1f} and {means[1]:.1f}")
    addon.unregister()


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else FIGURE)
