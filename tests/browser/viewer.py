#!/usr/bin/env python3
"""The viewer page in real headless Chromium (Debian's /usr/bin/chromium), driven by Playwright.

Against a running `recoil serve` (--url): the page loads, lists clips, plays one (the canvas is
not blank and moves), a scripted push over the page's WebSocket session produces predicted and
continuation frames, the canvas changes after the push (pixel difference), the plots have data,
and nothing was logged to the console as an error. Measures the draw rate (requestAnimationFrame
timestamps), the drawing resolution the page chose for it, and push -> first reply latency and
prints them; asserts no timing.

    python3 tests/browser/viewer.py --url http://127.0.0.1:PORT [--screenshots docs/] [--token T]

With --token (a server with auth.tokens_file set), a first page without the token must show the
token form, and the whole run then goes through `/#token=T`. With --own-bvh FILE, the file is
then given to the page's file input as a user would: the page must play it on its own skeleton,
stream its poses, and a push on it must come back on that skeleton.

Prints one JSON summary line last; exits 0 when every check passed. If Playwright is missing it
creates a venv (RECOIL_PY_VENV, default $TMPDIR/recoil-browser-venv), pip-installs it there and
re-runs itself with that interpreter. No browser is downloaded: it uses the system Chromium.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHROMIUM = os.environ.get("RECOIL_CHROMIUM", "/usr/bin/chromium")
# Flags for a closed network and a root user (no sandbox), and nothing that phones home.
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# Every loop below is bounded by these (milliseconds).
LOAD_MS, REPLY_MS = 60_000, 30_000


def ensure_playwright():
    try:
        import playwright  # noqa: F401
        return
    except ImportError:
        pass
    if os.environ.get("RECOIL_PY_REEXEC"):
        sys.exit("playwright is still missing after installing it into the venv")
    venv = os.environ.get("RECOIL_PY_VENV") or os.path.join(tempfile.gettempdir(), "recoil-browser-venv")
    py = os.path.join(venv, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", venv])
    if subprocess.run([py, "-c", "import playwright"], capture_output=True).returncode != 0:
        subprocess.check_call([py, "-m", "pip", "install", "-q", "playwright"])
    os.execve(py, [py, *sys.argv], dict(os.environ, RECOIL_PY_REEXEC="1"))


def canvas_pixels(page):
    """The 3D view's pixels (RGBA, downscaled to 160x90) as a list of ints."""
    return page.evaluate("window.recoil.snapshot()")


def difference(a, b):
    """Share of pixels whose colour changed by more than 24 levels in some channel."""
    changed = sum(1 for i in range(0, len(a), 4)
                  if max(abs(a[i + k] - b[i + k]) for k in range(3)) > 24)
    return changed / (len(a) // 4)


def distinct_colours(px):
    return len({tuple(px[i:i + 3]) for i in range(0, len(px), 4)})


def set_range(page, element_id, value):
    """Moves a slider as a user would: sets its value and fires `input`."""
    page.evaluate("""([id, v]) => { const e = document.getElementById(id); e.value = v;
        e.dispatchEvent(new Event('input', { bubbles: true })); }""", [element_id, value])


def measure_fps(page, ms=2000):
    """Frames per second over `ms` of requestAnimationFrame callbacks, and the worst gap."""
    return page.evaluate("""(ms) => new Promise((done) => {
        const t = [];
        const step = (now) => {
            t.push(now);
            if (now - t[0] < ms) requestAnimationFrame(step);
            else {
                let worst = 0;
                for (let i = 1; i < t.length; i++) worst = Math.max(worst, t[i] - t[i - 1]);
                done({ fps: 1000 * (t.length - 1) / (t[t.length - 1] - t[0]), worst_ms: worst, frames: t.length });
            }
        };
        requestAnimationFrame(step);
    })""", ms)


def asks_for_token(browser, url, check):
    """Without a token, a server with auth on shows the page's token form (and no data)."""
    page = browser.new_page()
    page.goto(url + "/", wait_until="load")
    try:
        page.wait_for_selector("#auth:not([hidden])", timeout=LOAD_MS)
        why = page.text_content("#auth-why")
        check("token" in why, f"token form says {why!r}")
    except Exception as e:  # noqa: BLE001 - reported as a failure
        check(False, f"no token form without a token: {e}")
    page.close()


def own_capture(page, path, check, shots=None):
    """The user's own BVH: read by the server, played on its skeleton, pushed."""
    old = page.evaluate("window.recoil.sessionId")
    page.wait_for_function("window.recoil.mode === 'clip'", timeout=REPLY_MS)
    page.set_input_files("#bvh", path)
    try:
        page.wait_for_function("(old) => window.recoil.clip && window.recoil.clip.own && window.recoil.trace "
                               "&& window.recoil.sessionId && window.recoil.sessionId !== old",
                               arg=old, timeout=LOAD_MS)
    except Exception as e:  # noqa: BLE001 - reported as a failure
        check(False, f"the page did not play {path} on its own skeleton: {e}; "
                     f"status {page.text_content('#status')!r}")
        return None
    joints = page.evaluate("window.recoil.skeleton.joints.length")
    info = page.text_content("#clip-info")
    check("mapped onto" in info, f"the mapping is not shown: {info!r}")
    sent = page.evaluate("window.recoil.posesSent")
    page.wait_for_timeout(1200)
    streamed = page.evaluate("window.recoil.posesSent") - sent
    check(streamed > 10, f"only {streamed} poses streamed in 1.2 s")
    before = canvas_pixels(page)
    last = page.evaluate("window.recoil.eventId")
    set_range(page, "angle", 90)
    set_range(page, "force", 250)
    page.click("#push")
    try:
        page.wait_for_function("(id) => window.recoil.reply && window.recoil.reply.id === id "
                               "&& window.recoil.reply.done", arg=last + 1, timeout=REPLY_MS)
    except Exception as e:  # noqa: BLE001 - reported as a failure
        check(False, f"a push on the own capture got no whole reply: {e}; "
                     f"errors {page.evaluate('window.recoil.errors')}")
        return None
    reply = page.evaluate("""() => { const r = window.recoil.reply; return {
        continuation: r.continuation.length, total: r.total,
        reply_joints: [...new Set(r.continuation.map((p) => p.rotations.length))],
        clip: r.retrieval && r.retrieval.clip_name } }""")
    check(reply["continuation"] > 0 and reply["continuation"] == reply["total"], f"own continuation: {reply}")
    check(reply["reply_joints"] == [joints], f"the reply is not on the file's {joints} joints: {reply}")
    page.wait_for_function("window.recoil.plots.bars > 0", timeout=REPLY_MS)
    if shots:
        page.screenshot(path=os.path.join(shots, "viewer-own-capture.png"))
    diff = difference(before, canvas_pixels(page))
    check(diff > 0.001, f"the canvas did not change after the push on the own capture ({diff:.4f})")
    return {"file": os.path.basename(path), "joints": joints, "poses_streamed_1_2s": streamed, **reply}


def wait_reply(page, condition, console_errors):
    """Waits for a push's reply; on a timeout, fails with what the page knew of it (its status
    line, the reply so far, its errors), not only the condition that did not come true."""
    try:
        page.wait_for_function(condition, timeout=REPLY_MS)
    except Exception as e:  # noqa: BLE001 - re-raised with the page's state
        state = page.evaluate("""() => { const r = window.recoil.reply; return {
            status: document.querySelector('#status')?.textContent, errors: window.recoil.errors,
            reply: r && { id: r.id, predicted: !!r.predicted, retrieval: !!r.retrieval,
                          continuation: r.continuation.length, total: r.total, done: !!r.done } } }""")
        raise RuntimeError(f"no reply within {REPLY_MS} ms: {state}, console {console_errors}") from e


def run(url, shots, token=None, own_bvh=None):
    from playwright.sync_api import sync_playwright

    failures, console_errors = [], []

    def check(ok, what):
        if not ok:
            failures.append(what)
        return ok

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        if token:
            asks_for_token(browser, url, check)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("console", lambda m: m.type == "error" and console_errors.append(m.text))
        page.on("pageerror", lambda e: console_errors.append(str(e)))
        # With auth on, the token comes in the address's fragment, as a user would paste it.
        # Screenshots for the docs are drawn at full resolution; otherwise the page lowers its
        # drawing resolution as software rendering needs (its dynamic resolution).
        query = "?resolution=full" if shots else ""
        page.goto(url + "/" + query + (f"#token={token}" if token else ""), wait_until="load")
        page.wait_for_function("window.recoil && window.recoil.ready === true", timeout=LOAD_MS)
        clips = page.evaluate("window.recoil.clips.length")
        options = page.locator("#clip option").count()
        check(clips > 0 and options == clips, f"clip list: {options} options for {clips} clips")
        # A walk, so the push lands on steady motion.
        walk = page.evaluate("(window.recoil.clips.find(c => c.motion === 'walk') || window.recoil.clips[0]).id")
        page.select_option("#clip", str(walk))
        page.wait_for_function(f"window.recoil.clip && window.recoil.clip.id === {walk} && window.recoil.trace",
                               timeout=LOAD_MS)
        page.wait_for_function("window.recoil.sessionId", timeout=LOAD_MS)
        page.wait_for_timeout(500)
        a = canvas_pixels(page)
        page.wait_for_timeout(400)
        b = canvas_pixels(page)
        check(distinct_colours(a) > 20, f"the canvas is blank ({distinct_colours(a)} colours)")
        check(difference(a, b) > 0, "the clip does not play: two frames 0.4 s apart are identical")
        drawn = page.evaluate("window.recoil.framesDrawn")
        check(drawn > 10, f"only {drawn} frames drawn")
        fps = measure_fps(page)
        resolution = page.evaluate("window.recoil.resolution")
        check(0 < resolution <= 1, f"drawing resolution {resolution}")
        if shots:
            page.screenshot(path=os.path.join(shots, "viewer-before-push.png"))
        # The scripted push: right shoulder, from the front, 300 N for 0.1 s (30 N·s, level C).
        page.select_option("#exertion", "right_shoulder")
        set_range(page, "angle", 180)
        set_range(page, "force", 300)
        level = page.text_content("#level")
        check(level.startswith("C"), f"30 N·s shows level {level!r}")
        before = canvas_pixels(page)
        page.click("#push")
        wait_reply(page, "window.recoil.reply && window.recoil.reply.done", console_errors)
        reply = page.evaluate("""() => { const r = window.recoil.reply; return {
            predicted: r.predicted ? r.predicted.poses.length : 0, continuation: r.continuation.length,
            total: r.total, clip: r.retrieval && r.retrieval.clip_name } }""")
        check(reply["predicted"] > 0, f"no predicted frames: {reply}")
        check(reply["continuation"] > 0 and reply["continuation"] == reply["total"], f"continuation: {reply}")
        check(bool(reply["clip"]), f"no retrieved clip name: {reply}")
        page.wait_for_function("window.recoil.plots.bars > 0 && window.recoil.plots.comPoints > 0",
                               timeout=REPLY_MS)
        plots = page.evaluate("window.recoil.plots")
        after = canvas_pixels(page)
        diff = difference(before, after)
        check(diff > 0.001, f"the canvas did not change after the push ({diff:.4f})")
        latency = page.evaluate("window.recoil.latency")
        info = {k: page.text_content(f"#r-{k}") for k in ("clip", "subset", "score", "flags", "timings")}
        check(all(v and v != "–" for v in info.values()), f"reply panel: {info}")
        if shots:
            page.screenshot(path=os.path.join(shots, "viewer-after-push.png"))
        # A second push on the same session: the steady-state latency (the first one also
        # pays for the session's first engine call).
        page.wait_for_function("window.recoil.mode === 'clip'", timeout=REPLY_MS)
        set_range(page, "angle", 0)
        page.click("#push")
        page.wait_for_function("window.recoil.reply && window.recoil.reply.id === 2 && window.recoil.reply.done",
                               timeout=REPLY_MS)
        second = page.evaluate("window.recoil.latency")
        # The server's own share: push received to reaction ready (Retrieval.timings.total_us).
        server_us = page.evaluate("window.recoil.reply.retrieval.timings.total_us")
        # Drag to aim: press on the character's back, drag sideways across the screen, release.
        page.wait_for_function("window.recoil.mode === 'clip'", timeout=REPLY_MS)
        set_range(page, "angle", 0)
        set_range(page, "force", 100)
        dragged, at, pressed = None, None, False
        # The character walks on while the test reads where its back is and presses there; on
        # a loaded machine the press can land where the back was. A press that picked no body
        # part starts no drag (window.recoil.drag stays null): read the position again and
        # press again, a few times.
        for _ in range(5):
            at = page.evaluate("window.recoil.screenOf('back')")
            if at is None:
                break
            page.mouse.move(at["x"], at["y"])
            page.mouse.down()
            pressed = page.evaluate("window.recoil.drag != null")
            if not pressed:
                page.mouse.up()
                continue
            for k in range(1, 9):
                page.mouse.move(at["x"] + 8 * k, at["y"] + 2 * k)
            page.mouse.up()
            break
        if check(at is not None, "no screen position for the back") and \
                check(pressed, "five presses on the character's back picked no body part"):
            try:
                page.wait_for_function("window.recoil.reply && window.recoil.reply.id === 3 "
                                       "&& window.recoil.reply.done", timeout=REPLY_MS)
                dragged = page.evaluate("() => { const r = window.recoil.reply; return { angle: r.push.angle, "
                                        "newtons: r.push.newtons, continuation: r.continuation.length } }")
                check(dragged["continuation"] > 0, f"the dragged push got no continuation: {dragged}")
                check(dragged["angle"] != 0 or dragged["newtons"] != 100,
                      f"the drag did not aim the push: {dragged}")
            except Exception as e:  # noqa: BLE001 - reported as a failure
                check(False, f"a drag on the character sent no push: {e}")
        own = own_capture(page, own_bvh, check, shots) if own_bvh else None
        errors = page.evaluate("window.recoil.errors")
        check(not errors, f"page errors: {errors}")
        check(not console_errors, f"console errors: {console_errors}")
        browser.close()
    return {
        "clips": clips, "reply": reply, "plots": plots, "pixel_change_after_push": round(diff, 4),
        "fps": round(fps["fps"], 1), "worst_frame_gap_ms": round(fps["worst_ms"], 1),
        "resolution": round(resolution, 2),
        "push_to_first_message_ms": round(latency.get("sendToMessageMs", -1), 2),
        "push_to_first_drawn_ms": round(latency.get("sendToDrawMs", -1), 2),
        "second_push_to_first_message_ms": round(second.get("sendToMessageMs", -1), 2),
        "second_push_to_first_drawn_ms": round(second.get("sendToDrawMs", -1), 2),
        "second_push_server_ms": round(server_us / 1000, 2),
        "dragged_push": dragged,
        "own_capture": own,
        "failures": failures,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--screenshots", help="folder for before/after screenshots")
    ap.add_argument("--token", help="bearer token of a server with auth on: the page must ask for "
                    "one without it, and work with it")
    ap.add_argument("--own-bvh", help="a BVH of another skeleton to give the page's file input")
    args = ap.parse_args()
    if not os.path.exists(CHROMIUM):
        sys.exit(f"no Chromium at {CHROMIUM} (apt-get install -y chromium)")
    ensure_playwright()
    summary = run(args.url.rstrip("/"), args.screenshots, args.token, args.own_bvh)
    print(json.dumps(summary))
    sys.exit(1 if summary["failures"] else 0)


if __name__ == "__main__":
    main()
