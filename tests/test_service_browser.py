"""The web page in a real browser: headless Chromium (Debian ``chromium`` + ``chromium-driver``) driven by Selenium.

A live service (uvicorn in a thread, loopback, with a token) over a small SQLite memory; the test loads ``/ui``,
enters the token, runs a query, and checks that the top answer shown is the API's and that the plan highlights its
box (the rest faded). A screenshot is saved to ``runs/test-artifacts/service-page.png`` (``FRAME_ARTIFACTS_DIR``
overrides the folder; ``runs/`` is git-ignored).

Without Chromium, chromedriver or selenium the test skips saying what to install; with ``FRAME_REQUIRE_BROWSER=1``
(set by ``.ci/run``, which installs them) it fails instead.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("fastapi")
from tests._fixtures import random_probe_set

from frame_retrieval.memory.db import create_store
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.probes import ensure_cache
from frame_retrieval.service import create_app

CHROMIUM = os.environ.get("FRAME_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("FRAME_CHROMEDRIVER", "/usr/bin/chromedriver")
TOKEN = "browser-test-token"
D = 6
ATTRS = ["cat_table", "cat_chair", "mat_wood", "mat_metal", "super_seating_furniture"]


def _browser_or_skip() -> Any:
    why = ""
    try:
        from selenium import webdriver
    except ImportError:
        why = "selenium is not installed (pip install -e '.[test]')"
    else:
        for path in (CHROMIUM, CHROMEDRIVER):
            if not (Path(path).is_file() or shutil.which(path)):
                why = f"{path} is missing (apt-get install chromium chromium-driver)"
    if why:
        msg = f"The browser test needs headless Chromium: {why}. .ci/run installs it and sets FRAME_REQUIRE_BROWSER=1."
        if os.environ.get("FRAME_REQUIRE_BROWSER") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return webdriver


def _memory(root: Path) -> tuple[Path, Path]:
    probes = random_probe_set(ATTRS, D)
    probes.save(root / "probes")
    rng = np.random.default_rng(3)
    cats = ["Table", "Chair", "Cabinet", "Sofa"]
    n = 16
    scene = Scene(
        scene_id="house_000",
        objects=[ObjectNode(object_id=f"o{i:02d}", asset_id=f"a{i}", category=cats[i % 4], room=f"r{i % 2}",
                            center=(float(i % 4) * 1.5 + 6 * (i % 2), float(i // 4) * 1.2, 0.5),
                            size=(0.9, 0.7, 0.8), caption=f"a {cats[i % 4].lower()}")
                 for i in range(n)],
        arrays={"visual": rng.normal(size=(n, D)).astype(np.float32)},
        rooms=[Room("r0", "kitchen"), Room("r1", "living_room")],
    )
    ensure_cache(scene, probes)
    store = create_store(root / "memory.db")
    store.save(scene)
    store.close()
    return root / "memory.db", root / "probes"


@pytest.fixture
def live(tmp_path: Path) -> Iterator[tuple[str, Any]]:
    import uvicorn

    memory, probes = _memory(tmp_path)
    app = create_app(memory, probes, token=TOKEN)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "the test server did not start"
    yield f"http://127.0.0.1:{port}", app
    server.should_exit = True
    thread.join(10)


def test_page_runs_a_query_and_highlights_the_answer(live: tuple[str, Any]) -> None:
    webdriver = _browser_or_skip()
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    url, app = live
    query = "a wooden table, preferably not metal"
    expected = app.state.service.query("house_000", query, top_k=5)
    best = expected["ranked"][0]["object_id"]
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--window-size=1400,900"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        driver.get(url + "/ui")
        wait = WebDriverWait(driver, 30)
        wait.until(ec.text_to_be_present_in_element((By.ID, "status"), "token"))  # 401 until the token is given
        driver.find_element(By.ID, "token").send_keys(TOKEN)
        driver.execute_script("document.getElementById('token').dispatchEvent(new Event('change'))")
        wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, "#scene option[value='house_000']")))
        box = driver.find_element(By.ID, "query")
        box.clear()
        box.send_keys(query)
        driver.find_element(By.ID, "run").click()
        wait.until(lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-answered") == "1")
        top = driver.find_element(By.ID, "top-answer")
        assert top.get_attribute("data-object-id") == best
        assert len(driver.find_elements(By.CSS_SELECTOR, "#ranked li")) == 5
        assert top.find_elements(By.CSS_SELECTOR, ".track")  # a bar per attribute of evidence
        assert "cat_table" in driver.find_element(By.ID, "decomposition").text
        hit = driver.find_elements(By.CSS_SELECTOR, "#plan rect.obj.best")
        assert [h.get_attribute("data-object-id") for h in hit] == [best]
        assert len(driver.find_elements(By.CSS_SELECTOR, "#plan rect.obj.hit")) == 5
        faded = driver.find_elements(By.CSS_SELECTOR, "#plan rect.obj:not(.hit)")
        assert len(faded) == 16 - 5 and float(faded[0].value_of_css_property("opacity")) < 0.5
        assert len(driver.find_elements(By.CSS_SELECTOR, "#plan rect.room")) == 2
        out = Path(os.environ.get("FRAME_ARTIFACTS_DIR", Path(__file__).resolve().parents[1] / "runs" / "test-artifacts"))
        out.mkdir(parents=True, exist_ok=True)
        shot = out / "service-page.png"
        assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
        # the API docs render from the package's own Swagger UI (no network: nothing else could load)
        driver.get(url + "/docs")
        title = WebDriverWait(driver, 30).until(ec.presence_of_element_located((By.CSS_SELECTOR, ".swagger-ui .info .title")))
        assert "FRAME retrieval service" in title.text
        wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, ".opblock")) >= 16)
        assert driver.save_screenshot(str(out / "service-docs.png"))
    finally:
        driver.quit()
