"""Check frames encoded by ehs-protocol with cantools.

Usage: python3 cantools_check.py FRAMES.json

FRAMES.json (written by tests/integration/cantools.rs) holds the DBC path
and, per frame: message name, CAN ID, data (hex), the E2E data ID used for
its counter, the expected physical signal values and value descriptions.

For every frame this script checks that cantools, reading the DBC:
- finds the message by ID, with the expected name and 8 data bytes;
- decodes every signal to the expected physical value (and no others);
- maps enumerated raw values to the expected value descriptions;
- re-encodes the raw signal values to exactly the same 8 bytes;
- verifies the AUTOSAR E2E Profile 2 CRC with
  cantools.autosar.check_profile2_crc / compute_profile2_crc, with the
  data ID passed explicitly (a DBC cannot carry Profile 2 data IDs for
  cantools), and that the data ID matches the DBC's E2EDataIDs attribute;
- rejects the frame after a single flipped bit (the check is not vacuous).
Exit status 0 only if every check passed; 2 if cantools is not installed.
"""

import json
import sys

try:
    import cantools
    import cantools.autosar
except ImportError:
    sys.stderr.write(
        "cantools is not installed for this python3: run `pip install cantools`\n"
    )
    sys.exit(2)


def close(a, b):
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1.0)


def check_frame(db, frame):
    errors = []
    name = frame["name"]
    data = bytes.fromhex(frame["data"])
    data_id = frame["data_id"]
    msg = db.get_message_by_frame_id(frame["id"])
    if msg.name != name:
        errors.append(f"ID 0x{frame['id']:03X} is {msg.name} in the DBC, expected {name}")
    if msg.length != 8 or len(data) != 8:
        errors.append(f"{name}: length {msg.length}/{len(data)}, expected 8")

    decoded = msg.decode(data, decode_choices=False, scaling=True)
    expected = frame["signals"]
    if set(decoded) != set(expected):
        errors.append(f"{name}: signals {sorted(decoded)} != expected {sorted(expected)}")
    for signal, value in expected.items():
        got = decoded.get(signal)
        if got is None or not close(float(got), float(value)):
            errors.append(f"{name}.{signal}: cantools {got}, expected {value}")

    with_choices = msg.decode(data, decode_choices=True, scaling=True)
    for signal, choice in frame["choices"].items():
        got = with_choices.get(signal)
        if str(got) != choice:
            errors.append(f"{name}.{signal}: cantools choice {got!r}, expected {choice!r}")

    raw = msg.decode(data, decode_choices=False, scaling=False)
    reencoded = msg.encode(raw, scaling=False, strict=False, padding=False)
    if bytes(reencoded) != data:
        errors.append(f"{name}: cantools re-encodes {bytes(reencoded).hex()}, frame {data.hex()}")

    counter = data[1] & 0x0F
    dbc_ids = msg.dbc.attributes["E2EDataIDs"].value.split(",")
    if int(dbc_ids[counter], 16) != data_id:
        errors.append(f"{name}: E2EDataIDs[{counter}] = {dbc_ids[counter]}, frame used {data_id:#04x}")
    if cantools.autosar.check_profile2_crc(data, data_id) is not True:
        errors.append(f"{name}: check_profile2_crc rejects {data.hex()}")
    if cantools.autosar.compute_profile2_crc(data, data_id) != data[0]:
        errors.append(f"{name}: compute_profile2_crc differs from byte 0")
    sealed = cantools.autosar.apply_profile2_crc(b"\x00" + data[1:], data_id)
    if bytes(sealed) != data:
        errors.append(f"{name}: apply_profile2_crc gives {bytes(sealed).hex()}")
    for bit in (0, 9, 63):
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        if cantools.autosar.check_profile2_crc(bytes(flipped), data_id) is not False:
            errors.append(f"{name}: CRC accepts a flip of bit {bit}")
    return errors


def main():
    if len(sys.argv) != 2:
        sys.stderr.write(__doc__)
        return 64
    with open(sys.argv[1], encoding="utf-8") as f:
        spec = json.load(f)
    db = cantools.database.load_file(spec["dbc"])
    errors = []
    for frame in spec["frames"]:
        errors.extend(check_frame(db, frame))
    for e in errors[:50]:
        print(e)
    print(f"cantools: {len(spec['frames'])} frames checked, {len(errors)} mismatches")
    return 0 if not errors and spec["frames"] else 1


if __name__ == "__main__":
    sys.exit(main())
