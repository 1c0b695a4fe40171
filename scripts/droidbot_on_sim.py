"""Run DroidBot's own exploration code on a simulated app served by `sage sim serve-adb`.

DroidBot's policy, UI transition graph, device state, events, input manager and ADB
adapter are DroidBot's, imported from a checkout of honeynet/droidbot. Only three
things are replaced, because the simulated device has no accessibility service and no
APK:

- views come from `uiautomator dump` (converted to the dicts DroidBot's accessibility
  app sends: the same fields, pre-order `temp_id`s, `parent`, `children`);
- `ADB.run_cmd` speaks the ADB transport protocol to the served device directly
  (what `adb -s SERIAL shell ...` does through the adb server), with the same command
  lines;
- the `App` is built from the package and launcher activity instead of an APK.

The DroidBot IME counts as connected (DroidBot's default), so `SetTextEvent` sends the
IME's set-text broadcast, which the simulated device implements.

Usage (scripts/droidbot-on-sim.sh runs it):
  python3 droidbot_on_sim.py --droidbot DIR --port P --package PKG --activity ACT \
      --policy dfs_greedy --events 600 --truth-log FILE --marks 50,100,200,300,600 --result OUT.json
It writes one JSON line to --result: the truth screens visited after each mark of DroidBot events.
For debugging a run, --dumps DIR keeps every dump, --trace FILE every shell command and
--states FILE every state DroidBot computes (its state string and the raw string hashed).
"""

import argparse
import json
import logging
import socket
import struct
import sys
import xml.etree.ElementTree as ET

A_CNXN = 0x4E584E43
A_OPEN = 0x4E45504F
A_OKAY = 0x59414B4F
A_CLSE = 0x45534C43
A_WRTE = 0x45545257
A_VERSION = 0x01000001


class Transport:
    """A host-side ADB transport connection to one device (no adb server)."""

    def __init__(self, host, port):
        self.sock = socket.create_connection((host, port))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.next_id = 1
        self.send(A_CNXN, A_VERSION, 256 * 1024, b"host::\0")
        cmd, _, _, _ = self.read()
        if cmd != A_CNXN:
            raise RuntimeError("the device did not answer CNXN")

    def send(self, cmd, arg0, arg1, data=b""):
        head = struct.pack(
            "<6I", cmd, arg0, arg1, len(data), sum(data) & 0xFFFFFFFF, cmd ^ 0xFFFFFFFF
        )
        self.sock.sendall(head + data)

    def recv(self, n):
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise RuntimeError("the device closed the connection")
            buf += chunk
        return buf

    def read(self):
        cmd, arg0, arg1, n, _, _ = struct.unpack("<6I", self.recv(24))
        return cmd, arg0, arg1, self.recv(n) if n else b""

    def shell(self, line):
        local = self.next_id
        self.next_id += 1
        self.send(A_OPEN, local, 0, b"shell:" + line.encode() + b"\0")
        out = b""
        while True:
            cmd, arg0, _, data = self.read()
            if cmd == A_WRTE:
                out += data
                self.send(A_OKAY, local, arg0)
            elif cmd == A_CLSE:
                return out
            # A_OKAY: the stream is open.


def views_from_dump(xml):
    """DroidBot's view list (`DroidBotAppConn.__view_tree_to_list`) of a dump."""
    root = ET.fromstring(xml)
    views = []

    def flag(node, name):
        return node.get(name) == "true"

    def walk(node, parent):
        b = node.get("bounds", "[0,0][0,0]").replace("][", ",").strip("[]").split(",")
        x1, y1, x2, y2 = (int(v) for v in b)
        cls = node.get("class") or None
        visible = node.get("visible-to-user", "true") == "true" and x2 > x1 and y2 > y1
        view = {
            "temp_id": len(views),
            "parent": parent,
            "class": cls,
            "resource_id": node.get("resource-id") or None,
            "text": node.get("text") or None,
            "content_description": node.get("content-desc") or None,
            "package": node.get("package") or None,
            "bounds": [[x1, y1], [x2, y2]],
            "size": "%d*%d" % (x2 - x1, y2 - y1),
            "checkable": flag(node, "checkable"),
            "checked": flag(node, "checked"),
            "clickable": flag(node, "clickable"),
            "enabled": flag(node, "enabled"),
            "focusable": flag(node, "focusable"),
            "focused": flag(node, "focused"),
            "scrollable": flag(node, "scrollable"),
            "long_clickable": flag(node, "long-clickable"),
            "selected": flag(node, "selected"),
            "is_password": flag(node, "password"),
            "editable": bool(cls)
            and (cls.endswith("EditText") or cls.endswith("AutoCompleteTextView")),
            "visible": visible,
            "children": [],
        }
        views.append(view)
        for child in node.findall("node"):
            view["children"].append(walk(child, view["temp_id"]))
        return view["temp_id"]

    tops = root.findall("node")
    if not tops:
        return None
    if len(tops) == 1:
        walk(tops[0], -1)
    else:
        # Several windows: one root above them, as the accessibility tree has one.
        holder = ET.Element("node", {"class": "android.widget.FrameLayout",
                                     "bounds": "[0,0][0,0]"})
        holder.extend(tops)
        walk(holder, -1)
    return views


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--droidbot", required=True, help="a checkout of honeynet/droidbot")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--package", required=True)
    ap.add_argument("--activity", required=True)
    ap.add_argument("--policy", default="dfs_greedy", choices=["dfs_greedy", "bfs_greedy"])
    ap.add_argument("--random", action="store_true", help="DroidBot's -random")
    ap.add_argument("--events", type=int, default=600)
    ap.add_argument("--truth-log", required=True)
    ap.add_argument("--marks", default="50,100,200,300,600")
    ap.add_argument("--seed", type=int, default=1, help="seeds Python's random (-random)")
    ap.add_argument("--result", required=True, help="where the JSON result goes")
    ap.add_argument("--dumps", help="a folder to keep every dump in (NNNNN.xml)")
    ap.add_argument("--trace", type=argparse.FileType("w"), help="write every shell command here")
    ap.add_argument("--states", type=argparse.FileType("w"),
                    help="write every state DroidBot computes here (JSON lines: state_str, raw)")
    args = ap.parse_args()

    sys.path.insert(0, args.droidbot)
    logging.basicConfig(level=logging.ERROR)
    import random

    random.seed(args.seed)
    import droidbot.device as ddevice
    from droidbot.adapter.adb import ADB
    from droidbot.app import App
    from droidbot.input_manager import InputManager

    transport = Transport("127.0.0.1", args.port)
    serial = "127.0.0.1:%d" % args.port

    class TransportADB(ADB):
        def run_cmd(self, extra_args):
            if isinstance(extra_args, str):
                extra_args = extra_args.split()
            if not extra_args or extra_args[0] != "shell":
                raise RuntimeError("not served: adb %s" % " ".join(extra_args))
            line = " ".join(extra_args[1:])
            if args.trace:
                args.trace.write(line + "\n")
            out = transport.shell(line).strip()
            return out.decode("utf-8", "replace")

    ddevice.ADB = TransportADB

    class SimulatedDevice(ddevice.Device):
        def get_views(self):
            # DroidBot's accessibility app waits for the screen; a dump of a screen
            # still loading fails and is taken again (never the previous file).
            xml = ""
            for _ in range(5):
                self.adb.shell("rm -f /sdcard/window_dump.xml")
                out = self.adb.shell("uiautomator dump /sdcard/window_dump.xml")
                if "dumped to" in out:
                    xml = self.adb.shell("cat /sdcard/window_dump.xml")
                    break
            if not xml.startswith("<?xml") and not xml.startswith("<hierarchy"):
                self.logger.warning("failed to get current views!")
                return None
            if args.dumps:
                self.dumps += 1
                with open("%s/%05d.xml" % (args.dumps, self.dumps), "w") as f:
                    f.write(xml)
            return views_from_dump(xml)

        def get_current_state(self):
            state = super().get_current_state()
            if args.states and state is not None:
                raw = state._DeviceState__get_state_str_raw()
                args.states.write(json.dumps({"state_str": state.state_str, "raw": raw}) + "\n")
            return state

    SimulatedDevice.dumps = 0
    device = SimulatedDevice(device_serial=serial, is_emulator=False, output_dir=None)
    device.droidbot_ime.connected = True

    app = App.__new__(App)
    app.logger = logging.getLogger("App")
    app.app_path = None
    app.output_dir = None
    app.package_name = args.package
    app.app_name = args.package
    app.main_activity = args.activity
    app.permissions = []
    app.activities = []
    app.possible_broadcasts = set()
    app.dumpsys_main_activity = None
    app.hashes = ["", "", ""]

    marks = sorted({int(m) for m in args.marks.split(",") if m})
    truth = open(args.truth_log)
    seen = set()
    lines = 0
    at = {}
    events = 0
    dumps_after = []

    def take_truth():
        nonlocal lines
        for line in truth.readlines():
            row = json.loads(line)
            lines += 1
            if row["functional"]:
                seen.add(row["screen"])

    manager = InputManager(device, app, args.policy, args.random, args.events, 0)
    add_event = manager.add_event

    def counted(event):
        nonlocal events
        add_event(event)
        events += 1
        take_truth()
        dumps_after.append(lines)
        if events in marks:
            at[events] = len(seen)

    manager.add_event = counted
    manager.start()
    take_truth()
    for m in marks:
        at.setdefault(m, len(seen))
    with open(args.result, "w") as f:
        f.write(json.dumps({
        "policy": args.policy + ("-random" if args.random else ""),
        "events": events,
        "truth_screens_visited": len(seen),
        "at": [{"events": m, "truth_visited": at[m]} for m in marks],
        "states": len(manager.policy.utg.G.nodes),
        "dumps": lines,
        "dumps_after_event": dumps_after,
    }) + "\n")


if __name__ == "__main__":
    main()
