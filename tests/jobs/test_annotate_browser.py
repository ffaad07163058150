"""The stroke-drawing page in a real browser: Debian's chromium, headless, driven by Selenium.

The server is the real application under uvicorn on a free localhost port. The tests draw with
pointer events, save and extract through the page's own buttons and keys, and check the file on
disk and the preview. Skipped, with the reason, only where chromium or its driver is not
installed (``make test`` installs them with apt when it can). With ``PLAUSIBLE_SCREENSHOTS=DIR``
the page is also saved as PNGs there.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from plausible.datasets import strokes_io
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--window-size=1400,850",
]
TOKEN = "browser-test-token"

missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
pytestmark = pytest.mark.skipif(
    bool(missing),
    reason=f"{' and '.join(missing)} not installed: `apt-get install chromium chromium-driver` "
    "(make test does it where apt is available)",
)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> tuple[Path, dict]:
    """One generated scene (320x240, a cylinder) without its strokes, and the generated annotation
    (which says where the object is)."""
    root = generate(
        tmp_path_factory.mktemp("data") / "strokes_browser",
        StrokeGeneratorConfig(
            annotations=1, kinds=("cylinder",), objects_per_scene=(1, 1), width=320, height=240, min_pixels=150, seed=5
        ),
        progress=False,
    )
    path = strokes_io.list_stroke_files(root)[0]
    generated = json.loads(path.read_text())
    shutil.rmtree(root / "strokes")
    return root, generated


@pytest.fixture(scope="module")
def server(dataset):
    """The application under uvicorn in a thread; yields the page's URL."""
    import uvicorn

    from plausible.jobs.catalogue.annotate.launcher import bind, page_url
    from plausible.jobs.catalogue.annotate.server import AnnotateConfig, create_app

    root, _ = dataset
    app = create_app(AnnotateConfig(str(root), str(root), TOKEN))
    sock = bind("127.0.0.1", 0)
    srv = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
    thread = threading.Thread(target=srv.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not srv.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield page_url("127.0.0.1", sock.getsockname()[1], TOKEN)
    srv.should_exit = True
    thread.join(timeout=30)
    app.state.preview.close()
    sock.close()


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in CHROMIUM_ARGS + [f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"]:
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    d.set_script_timeout(60)
    yield d
    d.quit()


def _shot(driver, name: str) -> None:
    folder = os.environ.get("PLAUSIBLE_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(Path(folder) / f"{name}.png"))


def _wait(driver, script: str, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while True:
        value = driver.execute_script(script)
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for: {script}\nmessage: {_message(driver)}")
        time.sleep(0.1)


def _message(driver) -> tuple[str, str]:
    return tuple(
        driver.execute_script("const m = document.getElementById('message'); return [m.className, m.textContent];")
    )


def _draw(driver, points_uv: np.ndarray) -> list[list[float]]:
    """Drag the pointer through image points (pixels); returns the image points the page maps the
    integer client positions sent to."""
    from selenium.webdriver.common.actions.action_builder import ActionBuilder
    from selenium.webdriver.common.actions.mouse_button import MouseButton

    clients = [
        [
            round(c)
            for c in driver.execute_script("return window.annotator.imageToClient(arguments[0], arguments[1]);", u, v)
        ]
        for u, v in points_uv
    ]
    sent = [
        driver.execute_script("return window.annotator.toImage(arguments[0], arguments[1]);", x, y) for x, y in clients
    ]
    ab = ActionBuilder(driver, duration=20)
    ab.pointer_action.move_to_location(*clients[0])
    ab.pointer_action.pointer_down(MouseButton.LEFT)
    for x, y in clients[1:]:
        ab.pointer_action.move_to_location(x, y)
    ab.pointer_action.pointer_up(MouseButton.LEFT)
    ab.perform()
    return sent


def _key(driver, key: str, ctrl: bool = False) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    chain = ActionChains(driver)
    if ctrl:
        chain = chain.key_down(Keys.CONTROL).send_keys(key).key_up(Keys.CONTROL)
    else:
        chain = chain.send_keys(key)
    chain.perform()


def _outline(generated) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-size (pixels) of the generated outline of the object."""
    pts = np.asarray(generated["annotations"][0]["strokes"][0]["points"])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, (hi - lo) / 2


def _polyline_distance(p: np.ndarray, poly: np.ndarray) -> float:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


@pytest.fixture(scope="module")
def drawn(driver, server, dataset):
    """Open the page, draw two geometric strokes and a symmetry stroke over the cylinder, save with Ctrl+S."""
    root, generated = dataset
    driver.get(server)
    _wait(driver, "return document.body.dataset.loaded;")
    c, h = _outline(generated)
    ring = c + 0.9 * h * np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 24)), np.sin(t)], axis=1)
    scribble = c + h * np.array([[-0.5, -0.4], [0.5, -0.2], [-0.5, 0.0], [0.5, 0.2], [-0.5, 0.4]])
    axis = c + h * np.array([[0.0, -1.1], [0.0, -0.3], [0.0, 0.4], [0.0, 1.1]])
    sent = [("geometric", _draw(driver, ring)), ("geometric", _draw(driver, scribble))]
    _key(driver, "s")
    sent.append(("symmetry", _draw(driver, axis)))
    _shot(driver, "1_drawn")
    _key(driver, "s", ctrl=True)
    _wait(driver, "return document.getElementById('message').className === 'ok';")
    _shot(driver, "2_saved")
    return root, generated, sent


def test_strokes_drawn_in_the_page_are_saved_as_the_schema_says(driver, drawn):
    root, generated, sent = drawn
    path = strokes_io.strokes_path(root, generated["scene_id"], generated["im_id"])
    sf = strokes_io.load_strokes(path, strict=True)  # the project's reader: the schema
    assert not sf.problems and len(sf.annotations) == 1
    ann = sf.annotations[0]
    assert ann.annotation_id == f"{generated['scene_id']:06d}_{generated['im_id']:06d}_00"
    assert [s.kind for s in ann.strokes] == [k for k, _ in sent]
    scale = driver.execute_script("return window.annotator.state.view.scale;")
    for stroke, (_, targets) in zip(ann.strokes, sent):
        targets = np.asarray(targets)
        got = stroke.points_uv
        assert len(got) >= len(targets)
        np.testing.assert_allclose(got[0], targets[0], atol=0.011)  # where the pointer went down
        np.testing.assert_allclose(got[-1], targets[-1], atol=0.5 / scale + 0.011)
        for t in targets:  # every position the pointer passed through was recorded...
            assert np.min(np.linalg.norm(got - t, axis=1)) < 0.5 / scale + 0.011
        for p in got:  # ...and nothing off its path
            assert _polyline_distance(p, targets) < 1.0 / scale + 0.011
    listed = driver.execute_script("return document.querySelector('#image-list li.current .count').textContent;")
    assert listed == "1"


def test_extract_in_the_page_shows_the_mesh_preview(driver, drawn):
    from PIL import Image

    _key(driver, "x")
    _wait(driver, "return document.querySelectorAll('#mesh-views img.mesh-view').length === 3;", timeout=120)
    _wait(
        driver, "return [...document.querySelectorAll('img.mesh-view')].every((i) => i.complete && i.naturalWidth > 0);"
    )
    _shot(driver, "3_extracted")
    for src in driver.execute_script("return [...document.querySelectorAll('img.mesh-view')].map((i) => i.src);"):
        rgb = np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).convert("RGB")).astype(int)
        mesh_px = np.count_nonzero(np.abs(rgb - 245).sum(axis=2) > 30)
        assert mesh_px > 0.05 * rgb.shape[0] * rgb.shape[1]  # the mesh fills part of each view
    volume = driver.execute_script("return document.getElementById('prop-volume').textContent;")
    assert float(volume.split()[0]) > 0
    n_points = driver.execute_script(
        "const s = window.annotator.state; return s.previews[s.annotations[s.current].annotation_id].points_uv.length;"
    )
    assert n_points > 50  # the selected points drawn over the image
    assert _message(driver)[0] == "ok"
    driver.find_element("css selector", 'img.mesh-view[data-view="side"]').click()  # enlarged over the image
    assert driver.find_element("id", "enlarged").is_displayed()
    _shot(driver, "3b_enlarged")
    _key(driver, "\ue00c")  # Escape
    assert not driver.find_element("id", "enlarged").is_displayed()


def test_a_bad_annotation_gets_an_error_in_the_page_and_nothing_is_written(driver, drawn):
    root, generated, _ = drawn
    path = strokes_io.strokes_path(root, generated["scene_id"], generated["im_id"])
    before = path.read_bytes()
    c, h = _outline(generated)
    _key(driver, "n")  # next object: only a symmetry stroke, which FORMATS.md does not allow
    assert not driver.find_elements("id", "mesh-views")  # the new object has no preview yet
    _key(driver, "s")
    _draw(driver, c + h * np.array([[-1.0, 0.0], [1.0, 0.1]]))
    _key(driver, "d")  # and look at the depth colour map meanwhile
    _wait(driver, "return window.annotator.state.img.depth && window.annotator.state.img.depth.complete;")
    driver.find_element("id", "save").click()
    _wait(driver, "return document.getElementById('message').className === 'error';")
    _shot(driver, "4_error_depth")
    cls, text = _message(driver)
    assert "not saved" in text and "no geometric stroke" in text
    assert path.read_bytes() == before
    _key(driver, "e")  # erase the stroke: the object is empty again and is not sent
    _draw(driver, c + h * np.array([[0.0, 0.05], [0.0, 0.05]]))
    strokes = "const s = window.annotator.state; return s.annotations[s.current].strokes.length;"
    assert driver.execute_script(strokes) == 0
    driver.find_element("id", "save").click()
    _wait(driver, "return document.getElementById('message').className === 'ok';")
    assert path.read_bytes() == before
    _key(driver, "u")  # undo brings the erased stroke back
    assert driver.execute_script(strokes) == 1


def test_a_failed_extract_shows_the_failure_code_and_reason(driver, drawn):
    _key(driver, "g")  # the second object (its symmetry stroke is back): a geometric stroke for it
    w = driver.execute_script("return window.annotator.state.img.rgb.naturalWidth;")
    _draw(driver, np.array([[w + 2.0, 20.0], [w + 6.0, 60.0], [w + 3.0, 90.0]]))  # beside the image: off it
    _key(driver, "x")
    code = _wait(driver, "const e = document.getElementById('failure-code'); return e && e.textContent;")
    _shot(driver, "5_failure")
    assert code == "failed: strokes_off_image"
    assert driver.find_element("id", "failure-reason").text
    assert _message(driver)[0] == "error"
