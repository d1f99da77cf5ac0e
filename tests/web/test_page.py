#!/usr/bin/env python3
"""The setup page of diminishd in a real browser (docs/web.md).

Starts diminishd on the ViSP cube with a box pasted into frames 56-59 (a live replay looping over
them), opens the page in Debian's headless chromium and drives it over the DevTools protocol the
way an installer would: the preview must show frames; a click on the preview where the box
stands places the ROI; the "On" button turns diminish on; the "Snapshot" button takes a snapshot,
and its output is scored inside the box against the untouched frame (the bounds of the daemon's
integration test: > 18 dB, and 6 dB above the frame with the box). Then the shape selector: an
ellipse dragged around the box replaces the cylinder and is scored the same way, and a polygon of
four clicked corners is added beside it. Screenshots are kept in OUT.

Exit 0 on success, 1 on a failure, 77 (skip) only when chromium cannot start or the data is
missing, saying which.
"""
import argparse
import base64
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

SKIP = 77
BOX = (270, 200, 70, 90)  # where the box stands in the first frame, and its size (pixels)
ROI_RADIUS_PX, ROI_HEIGHT_PX = 45, 100


def log(text):
    print("web test: " + text, flush=True)


def fail(text):
    log("FAILED: " + text)
    sys.exit(1)


def skip(text):
    log("SKIPPED: " + text)
    sys.exit(SKIP)


def run(command, **kwargs):
    result = subprocess.run(command, capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        fail(" ".join(command) + " exited " + str(result.returncode) + ":\n" + result.stdout + result.stderr)
    return result.stdout


class DevTools:
    """The DevTools protocol over one page's WebSocket: commands and their results."""

    def __init__(self, url):
        import websocket  # python3-websocket
        self.ws = websocket.create_connection(url, timeout=60, suppress_origin=True)
        self.next_id = 0

    def call(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(method + ": " + json.dumps(message["error"]))
                return message.get("result", {})

    def evaluate(self, expression):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(expression + ": " + json.dumps(result["exceptionDetails"]))
        return result["result"].get("value")

    def click(self, x, y):
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def click_element(self, element_id):
        box = self.evaluate("(() => { const e = document.getElementById('%s'); e.scrollIntoView({block: 'center'});"
                            " const r = e.getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; })()"
                            % element_id)
        self.click(box[0], box[1])

    def drag(self, x0, y0, x1, y1):
        self.call("Input.dispatchMouseEvent", type="mousePressed", x=x0, y=y0, button="left", clickCount=1)
        for k in range(1, 6):
            self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x0 + (x1 - x0) * k / 5, y=y0 + (y1 - y0) * k / 5,
                      button="left", buttons=1)
        self.call("Input.dispatchMouseEvent", type="mouseReleased", x=x1, y=y1, button="left", clickCount=1)

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", format="png")["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))


def wait_for(what, predicate, timeout):
    deadline = time.time() + timeout
    last = None
    while time.time() < deadline:
        try:
            last = predicate()
            if last:
                return last
        except Exception as e:  # the page or the daemon not there yet
            last = e
        time.sleep(0.25)
    fail("timed out waiting for " + what + " (last: " + repr(last) + ")")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin", required=True)
    parser.add_argument("--tests-bin", required=True)
    parser.add_argument("--cube", required=True)
    parser.add_argument("--intrinsics", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    if not os.path.isdir(args.cube):
        skip("no " + args.cube + " (Debian's visp-images-data)")
    chromium = shutil.which("chromium")
    if not chromium:
        skip("no chromium (tools/setup-debian.sh installs it)")
    try:
        import websocket  # noqa: F401
    except ImportError:
        skip("no python3-websocket (tools/setup-debian.sh installs it)")

    out = os.path.abspath(args.out)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out + "/state/models")

    # The model (frames 0-55) and the frames with the box (56-79), as the daemon test makes them.
    log("capturing the model and pasting the box")
    run([args.bin + "/diminish", "capture", args.cube, "--intrinsics", args.intrinsics, "--end", "56",
         "-o", out + "/state/models/cube.t3dm", "-q"])
    run([args.tests_bin + "/diminish_occluded_sequence", args.cube, args.intrinsics, out + "/state/models/cube.t3dm",
         "56", "80", ",".join(map(str, BOX)), out + "/box"])

    socket_path = out + "/ctl.sock"
    with open(out + "/diminishd.toml", "w") as f:
        f.write(f"""[store]
state_dir = "{out}/state"
[daemon]
socket = "{socket_path}"
source = "{out}/box/occluded"
intrinsics = "{args.intrinsics}"
replay_mode = "live"
replay_loop = true
replay_range = "0:4"
model = "cube"
output = "null"
[web]
listen = "127.0.0.1:0"
""")
    daemon_log = open(out + "/diminishd.log", "w")
    daemon = subprocess.Popen([args.bin + "/diminishd", "--config", out + "/diminishd.toml"], stdout=daemon_log,
                              stderr=subprocess.STDOUT)
    browser = None
    try:
        def status():
            text = subprocess.run([args.bin + "/diminishctl", "--socket", socket_path, "--json", "status"],
                                  capture_output=True, text=True, timeout=30).stdout
            return json.loads(text) if text.strip() else None

        url = wait_for("the page's address", lambda: (status() or {}).get("web", {}).get("url"), 60)
        log("daemon up, page at " + url)

        profile = out + "/chromium-profile"
        browser = subprocess.Popen([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                    "--remote-debugging-port=0", "--remote-allow-origins=*", "--user-data-dir=" + profile,
                                    "--window-size=1280,1000", "about:blank"],
                                   stdout=open(out + "/chromium.log", "w"), stderr=subprocess.STDOUT)
        port_file = profile + "/DevToolsActivePort"
        deadline = time.time() + 60
        while not os.path.exists(port_file) or not open(port_file).read().strip():
            if browser.poll() is not None or time.time() > deadline:
                skip("chromium cannot start (see " + out + "/chromium.log)")
            time.sleep(0.2)
        devtools_port = open(port_file).read().split()[0]
        targets = json.load(urllib.request.urlopen("http://127.0.0.1:%s/json/list" % devtools_port, timeout=30))
        page = next(t for t in targets if t.get("type") == "page")
        tab = DevTools(page["webSocketDebuggerUrl"])
        tab.call("Page.enable")
        tab.call("Runtime.enable")
        tab.call("Page.navigate", url=url)

        # The preview shows frames: the MJPEG image has the camera's size, and the state is shown.
        size = wait_for("preview frames", lambda: tab.evaluate(
            "(() => { const i = document.getElementById('preview');"
            " return i && i.naturalWidth > 0 ? [i.naturalWidth, i.naturalHeight] : null; })()"), 60)
        log("preview shows %dx%d frames" % tuple(size))
        wait_for("the state on the page", lambda: "ready" in (tab.evaluate("document.getElementById('state').textContent") or ""), 30)
        tab.screenshot(out + "/page-ready.png")

        # Diminish on, from its button; wait for the pose.
        tab.click_element("diminish-on")
        wait_for("tracking", lambda: ((status() or {}).get("diminish") or {}).get("pipeline_state") == "tracking", 90)
        log("diminishing and tracking")

        # Click on the preview where the box stands (its pixel in the output, scaled to the page).
        tab.evaluate("document.getElementById('radius-px').value = %d; document.getElementById('height-px').value = %d;"
                     " window.scrollTo(0, 0)" % (ROI_RADIUS_PX, ROI_HEIGHT_PX))
        rect = tab.evaluate("(() => { const r = document.getElementById('preview').getBoundingClientRect();"
                            " return [r.left, r.top, r.width, r.height]; })()")
        x = rect[0] + BOX[0] * rect[2] / size[0]
        y = rect[1] + BOX[1] * rect[3] / size[1]
        tab.click(x, y)
        rois = wait_for("the ROI from the click", lambda: (status() or {}).get("rois"), 30)
        log("ROI placed by the click: %s" % json.dumps(rois[0]))
        # The page says so once it has the reply (the status may show the ROI a moment before).
        wait_for("the page to say the ROI was placed",
                 lambda: "place ROI: done" in (tab.evaluate("document.getElementById('message').textContent") or ""), 30)

        # Let frames be diminished with it, then the page's own Snapshot button.
        start = (status() or {})["diminish"]["frames_diminished"]
        wait_for("frames diminished with the ROI", lambda: status()["diminish"]["frames_diminished"] > start + 15, 60)
        tab.click_element("snapshot")
        link = wait_for("the snapshot links", lambda: tab.evaluate(
            "(() => { const a = document.querySelector('#snapshot-links a:last-of-type'); return a ? a.href : null; })()"), 30)
        shot = json.loads(tab.evaluate("document.getElementById('snapshot-links').dataset.snapshot"))
        tab.screenshot(out + "/page-diminished.png")
        log("snapshot %s (frame %d, %s)" % (shot["name"], shot["source_index"], shot["pipeline_state"]))
        output_png = out + "/snapshot-output.png"
        with urllib.request.urlopen(link, timeout=30) as r, open(output_png, "wb") as f:
            f.write(r.read())
        if not shot["diminished"]:
            fail("the snapshot's frame was not diminished: " + json.dumps(shot))

        # Scored inside the box against the frame without it.
        name = "%06d.png" % (56 + shot["source_index"])
        untouched, mask = out + "/box/untouched/" + name, out + "/box/mask/" + name
        restored = json.loads(run([args.tests_bin + "/diminish_masked_psnr", output_png, untouched, mask]))
        input_png = out + "/state/snapshots/%s-input.png" % shot["name"]
        with_box = json.loads(run([args.tests_bin + "/diminish_masked_psnr", input_png, untouched, mask]))
        log("inside the box, frame %s: output %.1f dB, input with the box %.1f dB (%d pixels)"
            % (name, restored["psnr"], with_box["psnr"], restored["pixels"]))
        if restored["pixels"] < 500:
            fail("the box covers too little of frame " + name)
        if not (restored["psnr"] > 18.0 and restored["psnr"] > with_box["psnr"] + 6.0):
            fail("the box was not removed well enough")

        # Drag the ROI 40 pixels to the left on the preview: still one ROI, standing elsewhere.
        before = status()["rois"]
        tab.drag(x, y, x - 40 * rect[2] / size[0], y)
        # The page moves it in two commands (a placement where the drag ended, then the list with
        # it in the old one's place): wait for the page to say so, then for one ROI, elsewhere.
        wait_for("the page to say the ROI moved",
                 lambda: "moved" in (tab.evaluate("document.getElementById('message').textContent") or ""), 30)
        moved = wait_for("one ROI, moved", lambda: (lambda rois: rois if len(rois) == 1 and rois[0]["base"] != before[0]["base"]
                                                     else None)(status()["rois"] or []), 30)
        shift = sum((a - b) ** 2 for a, b in zip(moved[0]["base"], before[0]["base"])) ** 0.5
        log("the drag moved the ROI by %.3f model units (radius %.3f)" % (shift, before[0]["radius"]))
        if not shift > 0.2 * before[0]["radius"]:
            fail("the drag hardly moved the ROI")

        # An ellipse drawn around the box, as the installer of a fixed camera would: the page's
        # shape selector, then a drag across the box on the preview. The drag's rectangle is the
        # box's (over the looped frames 56-59), grown so that the ellipse inside it holds the box.
        masks = [out + "/box/mask/%06d.png" % (56 + i) for i in range(4)]
        boxes = [json.loads(run([args.tests_bin + "/diminish_masked_psnr", m, m, m]))["box"] for m in masks]
        bx0 = min(b[0] for b in boxes) - 4
        by0 = min(b[1] for b in boxes) - 4
        bx1 = max(b[0] + b[2] for b in boxes) + 4
        by1 = max(b[1] + b[3] for b in boxes) + 4
        cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
        rx, ry = (bx1 - bx0) / 2 * 2 ** 0.5, (by1 - by0) / 2 * 2 ** 0.5
        tab.evaluate("(() => { const s = document.getElementById('shape'); s.value = 'ellipse'; s.onchange(); })()")

        def page_xy(px, py):
            # Where output pixel (px, py) is on the page now (a button click may have scrolled it).
            r = tab.evaluate("(() => { window.scrollTo(0, 0); const r = document.getElementById('preview').getBoundingClientRect();"
                             " return [r.left, r.top, r.width, r.height]; })()")
            return r[0] + px * r[2] / size[0], r[1] + py * r[3] / size[1]
        tab.drag(*page_xy(cx - rx, cy - ry), *page_xy(cx + rx, cy + ry))
        region = wait_for("one image region from the drag", lambda: (lambda rois: rois if len(rois) == 1 and "outline" in rois[0]
                                                                    else None)(status()["rois"] or []), 30)
        log("ellipse drawn around the box: a region of %d corners" % len(region[0]["outline"]))
        start = status()["diminish"]["frames_diminished"]
        wait_for("frames diminished with the region", lambda: status()["diminish"]["frames_diminished"] > start + 15, 60)
        tab.click_element("snapshot")
        shot2 = wait_for("the region's snapshot", lambda: (lambda d: d if d and d["name"] != shot["name"] else None)(
            json.loads(tab.evaluate("document.getElementById('snapshot-links').dataset.snapshot") or "null")), 30)
        tab.screenshot(out + "/page-region.png")
        if not shot2["diminished"]:
            fail("the region's snapshot was not diminished: " + json.dumps(shot2))
        name = "%06d.png" % (56 + shot2["source_index"])
        output2 = out + "/state/snapshots/%s-output.png" % shot2["name"]
        untouched, mask = out + "/box/untouched/" + name, out + "/box/mask/" + name
        restored2 = json.loads(run([args.tests_bin + "/diminish_masked_psnr", output2, untouched, mask]))
        with_box2 = json.loads(run([args.tests_bin + "/diminish_masked_psnr", out + "/state/snapshots/%s-input.png" % shot2["name"],
                                    untouched, mask]))
        log("inside the box with the ellipse, frame %s: output %.1f dB, input with the box %.1f dB"
            % (name, restored2["psnr"], with_box2["psnr"]))
        if not (restored2["psnr"] > 18.0 and restored2["psnr"] > with_box2["psnr"] + 6.0):
            fail("the box was not removed well enough with the ellipse")

        # A polygon: four corners clicked, then "Finish polygon"; with "add" it joins the ellipse.
        tab.evaluate("(() => { const s = document.getElementById('shape'); s.value = 'polygon'; s.onchange();"
                     " document.getElementById('append').checked = true; })()")
        for px, py in [(40, 40), (110, 40), (110, 100), (40, 100)]:
            tab.click(*page_xy(px, py))
        tab.click_element("polygon-done")
        rois = wait_for("the ellipse and a polygon", lambda: (lambda rois: rois if len(rois) == 2 else None)(status()["rois"] or []), 30)
        if len(rois[1].get("outline", [])) != 4:
            fail("the polygon is not a region of 4 corners: " + json.dumps(rois[1]))
        wait_for("the list to show both regions", lambda: tab.evaluate(
            "document.querySelectorAll('#rois tbody tr').length") == 2, 30)
        log("polygon of 4 corners added beside the ellipse")

        # The page's machine endpoints, as a monitoring system reads them.
        metrics = urllib.request.urlopen(url + "metrics", timeout=30).read().decode()
        if "diminish_state{state=\"diminishing\"} 1" not in metrics:
            fail("/metrics does not say diminishing")
        log("passed; screenshots in " + out)
    finally:
        if browser:
            browser.terminate()
            try:
                browser.wait(20)
            except subprocess.TimeoutExpired:
                browser.kill()
        daemon.send_signal(signal.SIGTERM)
        try:
            code = daemon.wait(60)
        except subprocess.TimeoutExpired:
            daemon.kill()
            code = -1
        if code != 0:
            log("diminishd exited %s; its log: %s" % (code, out + "/diminishd.log"))


if __name__ == "__main__":
    main()
