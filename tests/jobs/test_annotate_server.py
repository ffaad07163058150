"""The annotation server (plausible/jobs/annotate): token, served files, uploads, save/load, extract.

Requests go through the real FastAPI application (Starlette's test client), the launcher runs as
a real process on a real socket, and "extract" is checked against the catalogue job on Ray.
"""

from __future__ import annotations

import http.client
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from fastapi.testclient import TestClient

from plausible.datasets import catalogue_io, strokes_io
from plausible.jobs.catalogue import job as build_catalogue
from plausible.jobs.catalogue.annotate import store
from plausible.jobs.catalogue.annotate.server import TOKEN_HEADER, AnnotateConfig, create_app
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate

TOKEN = "test-token-abc"
LIMIT = 64 * 1024


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """One generated scene (320x240) with a box and a cylinder, each annotated by the simulated annotator."""
    return generate(
        tmp_path_factory.mktemp("data") / "strokes_annot",
        StrokeGeneratorConfig(
            annotations=2,
            kinds=("box", "cylinder"),
            objects_per_scene=(2, 2),
            width=320,
            height=240,
            min_pixels=150,
            seed=5,
        ),
        progress=False,
    )


@pytest.fixture(scope="module")
def generated(dataset) -> dict:
    """The generated stroke file of the dataset's annotated image, as JSON."""
    return json.loads(strokes_io.list_stroke_files(dataset)[0].read_text())


@pytest.fixture(scope="module")
def app(dataset, tmp_path_factory):
    """The application, saving to a separate OUT (the dataset stays as generated)."""
    out = tmp_path_factory.mktemp("annot_out")
    application = create_app(AnnotateConfig(str(dataset), str(out), TOKEN, max_upload_bytes=LIMIT))
    yield application
    application.state.preview.close()


@pytest.fixture(scope="module")
def client(app) -> TestClient:
    return TestClient(app, headers={TOKEN_HEADER: TOKEN})


def _key(generated) -> tuple[int, int]:
    return generated["scene_id"], generated["im_id"]


def _rgb_rel(generated) -> str:
    return f"test/{generated['scene_id']:06d}/rgb/{generated['im_id']:06d}.png"


# --------------------------------------------------------------------------- token
def test_every_request_without_the_token_is_refused(app, generated):
    anon = TestClient(app)
    s, i = _key(generated)
    paths = ["/", "/static/app.js", "/static/style.css", "/api/images", f"/api/file/{_rgb_rel(generated)}"]
    paths += [f"/api/strokes/{s}/{i}", f"/api/depth/{s}/{i}.png"]
    for p in paths:
        assert anon.get(p).status_code == 403, p
        assert anon.get(p, params={"token": "wrong"}).status_code == 403, p
        assert anon.get(p, headers={TOKEN_HEADER: TOKEN[:-1]}).status_code == 403, p
        assert anon.get(p, params={"token": TOKEN}).status_code == 200, p
    r = anon.put(f"/api/strokes/{s}/{i}", content=json.dumps(generated))
    assert r.status_code == 403 and "token" in r.text
    assert not any(Path(app.state.store.strokes_root).rglob("*.json"))


def test_the_page_and_its_scripts_are_served_from_the_package_without_a_cdn(client):
    html = client.get("/").text
    assert f'data-token="{TOKEN}"' in html and "static/app.js" in html
    js = client.get("/static/app.js").text
    for text in (html, js, client.get("/static/style.css").text):
        assert "http://" not in text and "https://" not in text and "//cdn" not in text


# --------------------------------------------------------------------------- served files
def test_only_the_datasets_own_images_are_served(client, dataset, generated, tmp_path):
    rel = _rgb_rel(generated)
    r = client.get(f"/api/file/{rel}")
    assert r.status_code == 200 and r.content == (dataset / rel).read_bytes()
    outside = tmp_path / "secret.png"
    outside.write_bytes(b"\x89PNG not yours")
    link = dataset / "test" / "link_out.png"
    link.symlink_to(outside)
    try:
        refused = [
            "%2e%2e/%2e%2e/etc/passwd",  # URL-encoded ..
            f"test/%2e%2e/%2e%2e/{tmp_path.name}/secret.png",  # URL-encoded, into a sibling folder
            "%2Fetc%2Fpasswd",  # URL-encoded absolute path
            "%2F" + str(outside).lstrip("/").replace("/", "%2F"),
            "test/link_out.png",  # a symlink out of the dataset
            f"test/{generated['scene_id']:06d}/scene_camera.json",  # not an image
            "test/000999/rgb/000000.png",  # no such image
        ]
        for path in refused:
            r = client.get(f"/api/file/{path}")
            assert r.status_code == 404, path
            assert b"PNG not yours" not in r.content and b"root:" not in r.content
    finally:
        link.unlink()


def test_path_resolution_refuses_traversal_absolute_paths_and_symlinks_out(dataset, generated, tmp_path):
    rel = _rgb_rel(generated)
    assert store.resolve_dataset_file(dataset, rel) == (dataset / rel).resolve()
    outside = tmp_path / "x.png"
    outside.write_bytes(b"x")
    (dataset / "test" / "out_link.png").symlink_to(outside)
    try:
        for bad in (
            f"../{dataset.name}/{rel}",
            "../../../../etc/passwd",
            f"test/../../{tmp_path.name}/x.png",
            str(outside),
            "/etc/passwd",
            "test/out_link.png",
            "",
            "a\x00b.png",
        ):
            with pytest.raises(store.PathRefused):
                store.resolve_dataset_file(dataset, bad)
    finally:
        (dataset / "test" / "out_link.png").unlink()


# --------------------------------------------------------------------------- uploads
def _bad_uploads(generated) -> dict[str, tuple[bytes, str]]:
    s, i = _key(generated)
    ok_ann = generated["annotations"][0]

    def file_with(ann) -> bytes:
        return json.dumps({"scene_id": s, "im_id": i, "annotations": [ann]}).encode()

    return {
        "not json": (b"{annotations: [", "not valid JSON"),
        "wrong image": (json.dumps({**generated, "scene_id": s + 1}).encode(), f"was sent for scene {s}"),
        "bad kind": (file_with({**ok_ann, "strokes": [{"kind": "outline", "points": [[1, 2], [3, 4]]}]}), "kind"),
        "bad point": (
            file_with({**ok_ann, "strokes": [{"kind": "geometric", "points": [[1, 2], [3]]}]}),
            "strokes[0].points[1]",
        ),
        "bad id": (file_with({**ok_ann, "annotation_id": "../x"}), "annotation_id"),
        "no geometric": (
            file_with({**ok_ann, "strokes": [{"kind": "symmetry", "points": [[1, 2], [3, 4]]}]}),
            "no geometric stroke",
        ),
        "not a list": (json.dumps({"scene_id": s, "im_id": i, "annotations": {}}).encode(), "must be a list"),
    }


def test_malformed_uploads_get_a_clear_error_and_nothing_is_written(client, app, generated):
    s, i = _key(generated)
    target = app.state.store.write_path(app.state.store.dataset.image_keys()[0])
    for name, (body, expected) in _bad_uploads(generated).items():
        r = client.put(f"/api/strokes/{s}/{i}", content=body)
        assert r.status_code == 422, name
        assert r.json()["error"].startswith("not saved") and expected in r.json()["error"], (name, r.json())
        assert not target.exists(), name
        r = client.post(f"/api/extract/{s}/{i}", params={"index": 0}, content=body)
        assert r.status_code == 422 and expected in r.json()["error"], name


def test_uploads_over_the_size_limit_are_refused_unread(client, app, generated):
    s, i = _key(generated)
    ann = {"annotation_id": "big", "strokes": [{"kind": "geometric", "points": [[10.25, 20.5]] * 5000}]}
    body = json.dumps({"scene_id": s, "im_id": i, "annotations": [ann]}).encode()
    assert len(body) > LIMIT
    r = client.put(f"/api/strokes/{s}/{i}", content=body)
    assert r.status_code == 413 and "over the limit" in r.json()["error"]

    def chunks():  # no Content-Length: the limit is counted as the body streams in
        for k in range(0, len(body), 8192):
            yield body[k : k + 8192]

    r = client.put(f"/api/strokes/{s}/{i}", content=chunks())
    assert r.status_code == 413
    assert not app.state.store.write_path(app.state.store.dataset.image_keys()[0]).exists()


# --------------------------------------------------------------------------- save / load
def test_existing_annotations_load_then_save_round_trips_to_out(client, app, dataset, generated):
    s, i = _key(generated)
    first = client.get(f"/api/strokes/{s}/{i}").json()
    assert first["source"] == "dataset" and first["problems"] == []
    assert [a["annotation_id"] for a in first["annotations"]] == [a["annotation_id"] for a in generated["annotations"]]
    edited = {"scene_id": s, "im_id": i, "annotations": first["annotations"]}
    edited["annotations"][1]["strokes"].append({"kind": "geometric", "points": [[100.123, 50.456], [101.5, 52.0]]})
    dataset_file = strokes_io.list_stroke_files(dataset)[0]
    before = dataset_file.read_bytes()
    r = client.put(f"/api/strokes/{s}/{i}", content=json.dumps(edited))
    assert r.status_code == 200, r.text
    saved = Path(r.json()["saved"])
    assert saved == strokes_io.strokes_path(app.state.store.strokes_root, s, i) and saved.is_file()
    assert dataset_file.read_bytes() == before  # the dataset is not touched when OUT is given
    sf = strokes_io.load_strokes(saved, strict=True)
    assert [a.obj_id for a in sf.annotations] == [a.get("obj_id") for a in generated["annotations"]]
    np.testing.assert_allclose(sf.annotations[1].strokes[-1].points_uv, [[100.12, 50.46], [101.5, 52.0]])
    again = client.get(f"/api/strokes/{s}/{i}").json()
    assert again["source"] == "out"
    assert again["annotations"][1]["strokes"][-1]["points"] == [[100.12, 50.46], [101.5, 52.0]]
    counts = {(m["scene_id"], m["im_id"]): m["n"] for m in client.get("/api/images").json()["images"]}
    assert counts[(s, i)] == 2
    assert not list(saved.parent.glob(".*.tmp"))  # written through a temporary file, renamed


def test_an_annotation_id_used_by_another_image_is_refused(client, app, dataset, generated):
    s, i = _key(generated)
    other = strokes_io.strokes_path(dataset, s, i + 7)
    other.write_text(json.dumps({"scene_id": s, "im_id": i + 7, "annotations": [generated["annotations"][0]]}))
    try:
        r = client.put(f"/api/strokes/{s}/{i}", content=json.dumps(generated))
        assert r.status_code == 422 and "already used" in r.json()["error"]
    finally:
        other.unlink()


def test_the_strokes_root_is_out_when_given_or_when_the_dataset_is_read_only(tmp_path):
    assert store.choose_strokes_root(tmp_path, tmp_path / "o", True) == tmp_path / "o"
    assert store.choose_strokes_root(tmp_path, None, True) == tmp_path
    assert store.choose_strokes_root(tmp_path, None, False) == Path("out/annotate") / tmp_path.name
    assert store.is_writable_dir(tmp_path) and store.is_writable_dir(tmp_path / "not" / "yet")
    assert not store.is_writable_dir(Path("/proc/self"))


# --------------------------------------------------------------------------- extract
def test_extract_failure_gives_the_pipelines_code_and_reason(client, generated):
    s, i = _key(generated)
    ann = {"annotation_id": "off", "strokes": [{"kind": "geometric", "points": [[900, 900], [950, 910], [930, 980]]}]}
    r = client.post(
        f"/api/extract/{s}/{i}", params={"index": 0}, content=json.dumps({**generated, "annotations": [ann]})
    )
    assert r.status_code == 200
    p = r.json()
    assert p["status"] == "failed" and p["failure"] == "strokes_off_image" and p["reason"]
    r = client.post(f"/api/extract/{s}/{i}", params={"index": 3}, content=json.dumps(generated))
    assert r.status_code == 422 and "no annotation 3" in r.json()["error"]


def test_extract_gives_the_mesh_the_catalogue_job_makes_from_the_saved_file(
    client, app, dataset, generated, tmp_path, ray_local
):
    """The page's preview and `make run-catalogue` on the saved annotation: the same mesh."""
    s, i = _key(generated)
    edited = json.loads(json.dumps(generated))
    pts = np.asarray(edited["annotations"][1]["strokes"][0]["points"])
    edited["annotations"][1]["strokes"][0]["points"] = (pts + [0.337, -0.291]).tolist()  # as a person would
    previews = []
    for index in (1,):  # the second: its random stream depends on its place in the file
        r = client.post(f"/api/extract/{s}/{i}", params={"index": index}, content=json.dumps(edited))
        p = r.json()
        assert r.status_code == 200 and p["status"] == "ok", p
        assert set(p["views"]) == {"camera", "side", "top"} and all(
            v.startswith("data:image/png") for v in p["views"].values()
        )
        assert p["volume_cm3"] > 0 and len(p["bbox_size_mm"]) == 3 and len(p["points_uv"]) > 50
        previews.append((p["annotation_id"], catalogue_io.load_mesh(p["mesh_path"])))
    uv = np.asarray(p["points_uv"])
    drawn = np.asarray(edited["annotations"][1]["strokes"][0]["points"])
    assert np.all(uv.min(axis=0) > drawn.min(axis=0) - 10) and np.all(uv.max(axis=0) < drawn.max(axis=0) + 10)
    # save into the dataset itself, then the batch job on it
    app_ds = create_app(AnnotateConfig(str(dataset), str(dataset), TOKEN), preview=app.state.preview)
    r = TestClient(app_ds, headers={TOKEN_HEADER: TOKEN}).put(f"/api/strokes/{s}/{i}", content=json.dumps(edited))
    assert r.status_code == 200, r.text
    out = tmp_path / "cat"
    summary = build_catalogue.run(str(dataset), str(out), workers=1, recordings=False, progress=False)
    assert summary["counts"]["ok"] == 2
    for aid, preview_mesh in previews:
        batch = catalogue_io.load_mesh(catalogue_io.catalogue_dir(out) / catalogue_io.mesh_relpath(aid))
        assert batch.vertices.shape == preview_mesh.vertices.shape and batch.faces.shape == preview_mesh.faces.shape
        np.testing.assert_array_equal(batch.vertices, preview_mesh.vertices)
        np.testing.assert_array_equal(batch.faces, preview_mesh.faces)


# --------------------------------------------------------------------------- launcher
def test_the_launcher_listens_on_localhost_prints_a_token_url_and_refuses_raw_traversal(dataset, tmp_path):
    env = {**os.environ, "PYOPENGL_PLATFORM": "egl"}
    cmd = [sys.executable, "-m", "plausible", "annotate", "--dataset", str(dataset), "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd + ["--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        lines = [proc.stdout.readline(), proc.stdout.readline()]
        url = urlparse(lines[1].strip())
        assert url.scheme == "http" and url.hostname == "127.0.0.1", lines
        token = url.query.removeprefix("token=")
        assert len(token) >= 32 and token != TOKEN
        conn = http.client.HTTPConnection(url.hostname, url.port, timeout=30)
        deadline = time.monotonic() + 30
        while True:
            try:
                conn.request("GET", f"/?token={token}")
                break
            except ConnectionRefusedError:
                assert time.monotonic() < deadline
                time.sleep(0.2)
        assert conn.getresponse().read() and True
        for path, status in [
            ("/", 403),
            (f"/api/images?token={token}x", 403),
            (f"/api/images?token={token}", 200),
            (f"/api/file/../../../../etc/passwd?token={token}", 404),  # sent as is: no client normalisation
            (f"/api/file/test/../../../../../etc/hostname?token={token}", 404),
            (f"/api/file//etc/passwd?token={token}", 404),
        ]:
            conn.request("GET", path)
            r = conn.getresponse()
            body = r.read()
            assert r.status == status, (path, r.status, body[:200])
            assert b"root:" not in body
    finally:
        proc.terminate()
        proc.wait(timeout=30)
