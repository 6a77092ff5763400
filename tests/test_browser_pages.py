"""The two HTML pages in a real browser: the Meshcat replay and the report.

Headless Chromium (Debian's ``chromium``, installed by ``make install``) opens each page
from its file, as a user would double-click it; a page fails on any console error,
uncaught exception or failed load, and on any request that leaves the machine (no
network). What it rendered is judged from screenshots: the replay's 3-D canvas shows the
arms, the table and the pedestals filling the view; the report's figures are drawn, its
tables fit a 1,200 px window and its diagram zooms.
"""

from __future__ import annotations

import numpy as np
import pytest
from chromium import Browser, find_chromium, save_png

WIDTH, HEIGHT = 1200, 900


@pytest.fixture(scope="module")
def browser():
    path = find_chromium()
    if path is None:
        pytest.skip("no Chromium executable found (make install installs Debian's 'chromium' "
                    "package with apt-get; set HANDOVER_CHROMIUM to use another one)")
    with Browser(path) as b:
        yield b


def _assert_clean(page, name):
    assert page.errors() == [], f"{name}: {page.errors()}"
    assert page.network_requests() == [], f"{name} asked the network for {page.network_requests()}"


# --- the replay ----------------------------------------------------------------------------


def _orange(img):
    """Pixels of the object (the figures' object orange, lit and shaded)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 150) & (g > 50) & (g < 0.75 * r) & (b < 0.35 * r)


def _giver_blue(img):
    """Pixels of the giver arm's accent links (the figures' giver blue, lit and shaded)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (b > 90) & (b > 1.25 * g) & (b > 2.0 * r)


def _receiver_green(img):
    """Pixels of the receiver arm's accent links (the figures' receiver green)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (g > 80) & (g > 1.6 * r) & (g > 1.6 * b)


def _wood(img):
    """Pixels of the table's wooden top (tan: red > green > blue, not orange)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 120) & (g > 0.62 * r) & (g < 0.9 * r) & (b > 0.35 * r) & (b < 0.75 * r)


def _pedestal(img):
    """Pixels of the pedestals' dark blue-grey steel."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r < 110) & (g < 115) & (b < 125) & (b >= r) & (r > 20)


@pytest.fixture(scope="module")
def replay_html(tmp_path_factory):
    from handover_drake.scenario.replay import simulate_with_replay

    out = tmp_path_factory.mktemp("replay") / "replay.html"
    result, path = simulate_with_replay("moving", out, duration=2.5)
    assert result.exchange_pose is not None  # the camera is framed on this point
    return path


def test_replay_renders_offline_with_the_arms_on_pedestals_at_a_table(browser, replay_html,
                                                                        tmp_path):
    page = browser.new_page(WIDTH, HEIGHT)
    page.open(replay_html, settle=4.0)
    _assert_clean(page, "replay.html")
    rect = page.evaluate("(() => {const c = document.querySelector('canvas');"
                         " if (!c) return null; const r = c.getBoundingClientRect();"
                         " return [r.x, r.y, r.width, r.height];})()")
    assert rect is not None, "replay.html has no canvas"
    x, y, w, h = (round(v) for v in rect)
    assert w >= 0.9 * WIDTH and h >= 0.9 * HEIGHT  # the 3-D view fills the page
    img = page.screenshot()[y:y + h, x:x + w]
    save_png(img, tmp_path / "replay.png")
    # not blank: many colours, not one background
    assert len(np.unique(img.reshape(-1, 3) // 8, axis=0)) > 200
    giver, receiver = _giver_blue(img), _receiver_green(img)
    wood, steel = _wood(img), _pedestal(img)
    # each arm in its role's colour, as in the figures' key, and the object in its own
    for name, mask in (("the giver's arm", giver), ("the receiver's arm", receiver)):
        assert mask.mean() > 0.004, f"{name} covers {mask.mean():.2%} of the view"
    assert _orange(img).mean() > 0.0005, "the object is not seen in its orange"
    orange = giver | receiver  # the arms
    assert wood.mean() > 0.02, f"the table covers {wood.mean():.1%} of the view"
    assert steel.mean() > 0.02, f"the pedestals cover {steel.mean():.1%} of the view"
    # framed on the exchange: the two arms span a good part of the width, the table lies
    # below the arms and the pedestals reach lower than the table top
    cols = np.flatnonzero(orange.any(axis=0))
    assert cols[-1] - cols[0] > 0.4 * w, f"arms span {(cols[-1] - cols[0]) / w:.0%} of the width"
    rows = np.flatnonzero((orange | wood | steel).any(axis=1))
    span = (rows[-1] - rows[0]) / h
    assert span > 0.5, f"the scene spans {span:.0%} of the height"
    rows_arm = np.flatnonzero(orange.any(axis=1))
    rows_wood = np.flatnonzero(wood.any(axis=1))
    assert np.median(rows_wood) > np.median(rows_arm)


# --- the report ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def report_html(tmp_path_factory):
    from handover_drake.apps.report import build_report

    out = tmp_path_factory.mktemp("report")
    s = build_report(out, kth_path=out / "no-kth-data", simulation=True,
                     max_simulation_cases=1, argv=["handover-drake", "report"])
    assert s["sections"]["simulation"].startswith("ok"), s["sections"]["simulation"]
    return out / "index.html"


@pytest.fixture(scope="module")
def report_page(browser, report_html):
    page = browser.new_page(WIDTH, HEIGHT)
    page.open(report_html, settle=1.0)
    return page


def _loads_offline_without_errors(report_page):
    _assert_clean(report_page, "index.html")


def _fits_a_1200_px_window(report_page):
    assert report_page.evaluate("document.documentElement.scrollWidth") <= WIDTH
    tables = report_page.evaluate(
        "Array.from(document.querySelectorAll('table')).map(t => "
        "[Math.ceil(t.getBoundingClientRect().right), t.parentElement.clientWidth, "
        "t.scrollWidth, t.parentElement.scrollWidth])")
    assert len(tables) >= 4
    for right, box_width, width, box_scroll in tables:
        assert right <= WIDTH
        assert width <= box_width and box_scroll <= box_width  # no table scrolls in its box


def _figures_render(report_page, tmp_path):
    imgs = report_page.evaluate(
        "Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])")
    assert len(imgs) >= 6
    assert all(ok and w > 300 and h > 200 for ok, w, h in imgs), imgs
    n = len(imgs)
    for k in range(n):
        rect = report_page.evaluate(
            f"(() => {{const i = document.images[{k}]; i.scrollIntoView(); "
            "const r = i.getBoundingClientRect(); "
            "return [r.x + window.scrollX, r.y + window.scrollY, r.width, r.height];})()")
        x, y, w, h = rect
        assert w > 200 and h > 150 and x + w <= WIDTH + 0.5
        img = report_page.screenshot(clip={"x": x, "y": y, "width": w, "height": h})
        save_png(img, tmp_path / f"figure_{k}.png")
        ink = (img.astype(int).sum(axis=2) < 600).mean()  # anything not near-white
        assert ink > 0.02, f"figure {k} is blank ({ink:.1%} ink)"
        # drawn, not a placeholder: text, lines and fills in several shades
        assert len(np.unique(img.reshape(-1, 3) // 16, axis=0)) > 8


def _diagram_is_whole_and_zooms(report_page, tmp_path):
    info = report_page.evaluate(
        "(() => {const box = document.querySelector('.zoom'); if (!box) return null;"
        " const svg = box.querySelector('svg'); const r = svg.getBoundingClientRect();"
        " return {w: r.width, box: box.clientWidth, vb: svg.getAttribute('viewBox'),"
        " text: svg.textContent};})()")
    assert info is not None, "the report has no zoomable diagram"
    assert info["w"] <= info["box"] + 1
    rect = report_page.evaluate(
        "(() => {const s = document.querySelector('.zoom svg'); s.scrollIntoView();"
        " const r = s.getBoundingClientRect();"
        " return [r.x + window.scrollX, r.y + window.scrollY, r.width, r.height];})()")
    x, y, w, h = rect
    img = report_page.screenshot(clip={"x": x, "y": y, "width": w, "height": h})
    save_png(img, tmp_path / "diagram.png")
    ink = (img.astype(int).sum(axis=2) < 600).mean()
    assert ink > 0.03, f"the diagram is blank ({ink:.1%} ink)"
    assert "VectorLogSink" not in info["text"]
    assert "giver_controller" in info["text"] and "station" in info["text"]
    home = [float(v) for v in info["vb"].split()]
    report_page.evaluate("document.querySelector('.zoom button[data-zoom=in]').click()")
    zoomed = [float(v) for v in
              report_page.evaluate("document.querySelector('.zoom svg').getAttribute('viewBox')")
              .split()]
    assert zoomed[2] == pytest.approx(0.7 * home[2]) and zoomed[3] == pytest.approx(0.7 * home[3])
    report_page.evaluate("document.querySelector('.zoom button[data-zoom=fit]').click()")
    back = report_page.evaluate("document.querySelector('.zoom svg').getAttribute('viewBox')")
    assert [float(v) for v in back.split()] == pytest.approx(home)
    _assert_clean(report_page, "index.html after zooming")


def test_report_in_a_browser(report_page, tmp_path):
    """One test, so that parallel test workers build the report page once: it loads from
    its file with no console error and no request to the network; it fits a 1,200 px
    window; every figure is drawn; the diagram is shown whole and zooms."""
    _loads_offline_without_errors(report_page)
    _fits_a_1200_px_window(report_page)
    _figures_render(report_page, tmp_path)
    _diagram_is_whole_and_zooms(report_page, tmp_path)
