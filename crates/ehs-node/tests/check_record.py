"""Check a candump log written by `ehs-node --record` with cantools.

Usage: python3 check_record.py LOG DBC ANGLE_MIN_RAD ANGLE_MAX_RAD PS_PA

For every line `(seconds.micros) iface ID#HEXDATA` this script checks that:
- the timestamps never decrease;
- the ID is a message of the DBC and cantools decodes its 8 bytes;
- its AUTOSAR E2E Profile 2 CRC is valid (cantools.autosar.check_profile2_crc
  with the data ID of the DBC's E2EDataIDs attribute at the frame's counter);
- a Sensor frame's angle is valid and within [ANGLE_MIN_RAD, ANGLE_MAX_RAD],
  and its pressures P1, P2 are available and within [0, PS_PA].
It prints the frames per message and exits 0 only if every check passed and
ValveCommand, Sensor, HeartbeatController and HeartbeatJoint all occur;
2 if cantools is not installed.
"""

import re
import sys

try:
    import cantools
    import cantools.autosar
except ImportError:
    sys.stderr.write("cantools is not installed for this python3: run `pip install cantools`\n")
    sys.exit(2)

LINE = re.compile(r"^\((\d+)\.(\d{6})\) (\S+) ([0-9A-F]{3})#([0-9A-F]*)$")
REQUIRED = ("ValveCommand", "Sensor", "HeartbeatController", "HeartbeatJoint")


def main():
    if len(sys.argv) != 6:
        sys.stderr.write(__doc__)
        return 64
    log, dbc = sys.argv[1], sys.argv[2]
    angle_min, angle_max, ps_pa = (float(a) for a in sys.argv[3:6])
    db = cantools.database.load_file(dbc)
    errors = []
    counts = {}
    last_us = 0
    with open(log, encoding="ascii") as f:
        lines = f.read().splitlines()
    for n, line in enumerate(lines, 1):
        m = LINE.match(line)
        if not m:
            errors.append(f"line {n}: not a candump log line: {line!r}")
            continue
        stamp_us = int(m.group(1)) * 1_000_000 + int(m.group(2))
        if stamp_us < last_us:
            errors.append(f"line {n}: timestamp goes backwards")
        last_us = stamp_us
        frame_id, data = int(m.group(4), 16), bytes.fromhex(m.group(5))
        try:
            msg = db.get_message_by_frame_id(frame_id)
        except KeyError:
            errors.append(f"line {n}: ID 0x{frame_id:03X} is not in the DBC")
            continue
        counts[msg.name] = counts.get(msg.name, 0) + 1
        if len(data) != 8:
            errors.append(f"line {n}: {msg.name} has {len(data)} bytes")
            continue
        signals = msg.decode(data, decode_choices=False)
        data_ids = msg.dbc.attributes["E2EDataIDs"].value.split(",")
        data_id = int(data_ids[data[1] & 0x0F], 16)
        if cantools.autosar.check_profile2_crc(data, data_id) is not True:
            errors.append(f"line {n}: {msg.name} fails its Profile 2 CRC: {line}")
        if msg.name == "Sensor":
            angle = signals["Angle"]
            if angle <= -3.2768 + 1e-9 or not angle_min <= angle <= angle_max:
                errors.append(f"line {n}: angle {angle} rad outside [{angle_min}, {angle_max}]")
            for p in ("P1", "P2"):
                kpa = signals[p]
                if kpa == 65535 or not 0 <= kpa * 1e3 <= ps_pa:
                    errors.append(f"line {n}: {p} = {kpa} kPa outside [0, {ps_pa / 1e3}]")
    for name in REQUIRED:
        if counts.get(name, 0) == 0:
            errors.append(f"no {name} frame in the log")
    for e in errors[:30]:
        print(e)
    summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    print(f"check_record: {len(lines)} frames ({summary}), {len(errors)} errors")
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
