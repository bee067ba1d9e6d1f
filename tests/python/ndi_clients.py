"""Third-party NDI Combined API clients against clearance-sim-ndi (services/sim-ndi/tests).

Usage: ndi_clients.py ndicapi|sksurgery HOST PORT ROM1 ROM2

Prints one JSON object on stdout with what the client saw; the Rust test checks it.

- ndicapi: PlusToolkit's ndicapy module driven command by command as a Vega client does
  (INIT, VER, PHSR, PHRQ, PVWR from the .rom files, PINIT, PENA, TSTART, BX, TX, BX2, TSTOP),
  plus the errors the Vega's state machine gives (a command before INIT, a frame before
  TSTART, PENA before PINIT, a bad CRC is never sent by ndicapy so it is not tried here).
- sksurgery: scikit-surgerynditracker's NDITracker for a "vega" at HOST:PORT with the two
  .rom files: connect, start tracking, a few frames, stop, close. Its connection first pings
  the host with the system `ping` (ICMP, which a CI container may not allow); that probe is
  replaced here by a stand-in that reports the host up, the rest is the library's own code.
"""

import json
import math
import re
import sys
import time


def num(v):
    """A float for JSON: NaN (a missing tool) becomes null."""
    v = float(v)
    return None if math.isnan(v) else v


def ndicapi_session(host, port, roms):
    import ndicapy

    out = {"errors": {}}
    dev = ndicapy.ndiOpenNetwork(host, port)
    if not dev:
        raise SystemExit(f"ndiOpenNetwork({host}, {port}) failed")

    def cmd(text):
        """The reply and the error code (0 = none). ndicapy raises OSError("POLARIS 0x10:
        System not initialized") on an ERRORxx reply; older versions only set ndiGetError."""
        try:
            reply = ndicapy.ndiCommand(dev, text)
        except OSError as e:
            code = re.search(r"0x([0-9a-fA-F]+)", str(e))
            return None, int(code.group(1), 16) if code else -1
        return reply, ndicapy.ndiGetError(dev)

    # The state machine: nothing but INIT and VER before INIT.
    _, out["errors"]["phrq_before_init"] = cmd("PHRQ:*********1****")
    reply, err = cmd("INIT:")
    out["init"] = [reply, err]
    out["ver0"], out["errors"]["ver"] = cmd("VER:0")
    # A frame before TSTART (TX: ndicapi checks the ERROR reply to a binary command such as
    # BX with a binary CRC, so it reports a CRC error there, with a real Vega too).
    _, out["errors"]["tx_before_tstart"] = cmd("TX:0801")
    cmd("PHSR:01")
    out["phsr_to_free"] = ndicapy.ndiGetPHSRNumberOfHandles(dev)
    handles = []
    for rom in roms:
        _, err = cmd("PHRQ:*********1****")
        if err:
            raise SystemExit(f"PHRQ: error {err:#x}")
        h = ndicapy.ndiGetPHRQHandle(dev)
        if ndicapy.ndiPVWRFromFile(dev, h, rom) != 0:
            raise SystemExit(f"PVWR {rom}: error {ndicapy.ndiGetError(dev):#x}")
        handles.append(h)
    out["handles"] = handles
    _, out["errors"]["pena_before_pinit"] = cmd(f"PENA:{handles[0]:02X}D")
    cmd("PHSR:02")
    out["phsr_not_initialized"] = [
        ndicapy.ndiGetPHSRHandle(dev, i)
        for i in range(ndicapy.ndiGetPHSRNumberOfHandles(dev))
    ]
    for h in handles:
        _, err = cmd(f"PINIT:{h:02X}")
        if err:
            raise SystemExit(f"PINIT {h:02X}: error {err:#x}")
    cmd("PHSR:03")
    out["phsr_not_enabled"] = [
        ndicapy.ndiGetPHSRHandle(dev, i)
        for i in range(ndicapy.ndiGetPHSRNumberOfHandles(dev))
    ]
    for h in handles:
        _, err = cmd(f"PENA:{h:02X}D")
        if err:
            raise SystemExit(f"PENA {h:02X}: error {err:#x}")
    cmd("PHSR:04")
    out["phsr_enabled"] = ndicapy.ndiGetPHSRNumberOfHandles(dev)
    _, err = cmd("TSTART:")
    out["errors"]["tstart"] = err
    _, out["errors"]["pinit_while_tracking"] = cmd(f"PINIT:{handles[0]:02X}")

    bx = []
    for _ in range(3):
        _, err = cmd("BX:0801")
        bx.append(
            {
                "error": err,
                "frames": [ndicapy.ndiGetBXFrame(dev, bytes([h])) for h in handles],
                "transforms": [
                    ndicapy.ndiGetBXTransform(dev, bytes([h])) for h in handles
                ],
            }
        )
        time.sleep(0.05)
    out["bx"] = bx
    _, err = cmd("TX:0801")
    out["tx"] = {
        "error": err,
        "frames": [ndicapy.ndiGetTXFrame(dev, bytes([h])) for h in handles],
        "transforms": [ndicapy.ndiGetTXTransform(dev, bytes([h])) for h in handles],
    }
    # ndicapy has no BX2 accessors: the reply is checked (CRC, binary framing) by ndiCommand.
    _, out["errors"]["bx2"] = cmd("BX2:--6d=tools")
    _, out["errors"]["tstop"] = cmd("TSTOP:")
    ndicapy.ndiCloseNetwork(dev)
    return out


def sksurgery_session(host, port, roms):
    from sksurgerynditracker import nditracker

    # The host probe runs `ping -c 1 HOST`; ICMP is not the protocol under test.
    nditracker.call = lambda *args, **kwargs: 0
    tracker = nditracker.NDITracker(
        {
            "tracker type": "vega",
            "ip address": host,
            "port": port,
            "romfiles": roms,
            "use quaternions": True,
        }
    )
    out = {"capture": tracker._capture_string}
    tracker.start_tracking()
    frames = []
    for _ in range(4):
        handles, _stamps, frame_numbers, tracking, quality = tracker.get_frame()
        frames.append(
            {
                "handles": [int(h) for h in handles],
                "frames": [int(f) for f in frame_numbers],
                "tracking": [[num(v) for v in t.ravel()] for t in tracking],
                "quality": [num(q) for q in quality],
            }
        )
        time.sleep(0.05)
    out["frames"] = frames
    out["tools"] = [int(h) for h in tracker.get_tool_descriptions()[0]]
    tracker.stop_tracking()
    tracker.close()
    return out


def main():
    mode, host, port, rom1, rom2 = sys.argv[1:6]
    session = {"ndicapi": ndicapi_session, "sksurgery": sksurgery_session}[mode]
    print(json.dumps(session(host, int(port), [rom1, rom2])))


if __name__ == "__main__":
    main()
