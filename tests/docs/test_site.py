"""The documentation site builds strictly (a broken link, a missing page or a missing API reference
fails it), has a page per guide, works offline (no web fonts, no outside scripts or styles), and, where
Chromium is installed, renders: headless screenshots of the front page and two guides."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
MKDOCS = Path(sys.executable).parent / "mkdocs"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
GUIDES = {
    "specs", "running", "controllers", "trajectories", "disturbances", "robots", "studies", "statistics",
    "paper", "sim2real", "robot-logs", "dynamics", "gym", "python-api", "outputs",
}  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, DISABLE_MKDOCS_2_WARNING="true", NO_MKDOCS_2_WARNING="1")
    done = subprocess.run(
        [MKDOCS, "build", "--strict", "--site-dir", out], cwd=ROOT, capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.mark.expensive
def test_the_site_builds_strictly_with_every_guide_and_reference(site):
    pages = [p for p in site.rglob("*.html") if p.name != "404.html" and "assets" not in p.parts]
    assert len(pages) >= 15
    assert {p.stem for p in (site / "guides").glob("*.html")} == GUIDES
    for reference in ("cli", "spec", "kinds", "api", "files", "exit-codes"):
        assert (site / "reference" / f"{reference}.html").is_file()
    cli = (site / "reference" / "cli.html").read_text()
    assert "neuralpd run" in cli and "--seeds" in cli  # generated from the Typer app
    spec = (site / "reference" / "spec.html").read_text()
    assert "max_joint_speed" in spec and "measurement_noise" in spec  # generated from the JSON Schema
    api = (site / "reference" / "api.html").read_text()
    from neuralpd import api as python_api

    for name in python_api.__all__:  # a section per public name of the API, made from its docstring
        assert f'id="neuralpd.api.{name}"' in api, name
    assert "TrackingVectorEnv" in api and "configs/rose.yaml" in api  # the gym env, and the examples shown


@pytest.mark.expensive
def test_the_site_needs_no_network(site):
    outside = re.compile(r"""<(?:script|link|img|iframe)[^>]+(?:src|href)=["'](?:https?:)?//""", re.I)
    for page in site.rglob("*.html"):
        text = page.read_text()
        assert not outside.search(text), f"{page}: {outside.search(text).group(0)}"
        assert "fonts.googleapis" not in text and "fonts.gstatic" not in text, page
    for style in site.rglob("*.css"):
        assert "@import url(http" not in style.read_text(), style


@pytest.mark.expensive
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt install chromium)")
@pytest.mark.parametrize("page", ["index.html", "guides/statistics.html", "getting-started/first-experiment.html"])
def test_headless_chromium_renders_the_pages(site, tmp_path, page):
    from matplotlib import image

    shot = tmp_path / "shot.png"
    done = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=1280,1000",
            f"--screenshot={shot}",
            (site / page).as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    pixels = image.imread(shot)[..., :3]
    colours = np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50  # text, a header bar and navigation, not a blank or error page
    header = pixels[:40].reshape(-1, 3).mean(axis=0)
    assert header[2] > header[0] + 0.1  # the theme's indigo header bar: the styles loaded from file://
    if os.environ.get("NEURALPD_SCREENSHOTS"):  # to look at them: a folder to keep them in
        shutil.copyfile(shot, Path(os.environ["NEURALPD_SCREENSHOTS"]) / page.replace("/", "-").replace("html", "png"))
