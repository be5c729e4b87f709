#!/usr/bin/env python3
"""Regenerate assets/go2w.urdf from the authors' verbatim ../shared/reference/go2w.urdf.

What it changes, and nothing else:
  * every <visual> is dropped (they reference meshes we do not ship);
  * the duplicated fixed joint `radar_joint` is kept once;
  * the platform's STL collision becomes a 0.30 x 0.20 x 0.01 m box lying on the
    top face of the base collision box (z = +0.057 m), so the payload rests on a
    real surface (see docs/decisions.md, "Platform and payload placement");
  * the platform joint origin moves accordingly (rpy 0).
Inertias, masses, joint limits and all other numbers are untouched.

Usage: python3 assets/tools/clean_urdf.py ../shared/reference/go2w.urdf assets/go2w.urdf
"""
import sys
import xml.etree.ElementTree as ET

BASE_TOP_Z = 0.057  # top face of the base collision box 0.3762 x 0.0935 x 0.114
PLATFORM = (0.30, 0.20, 0.01)


def main(src: str, dst: str) -> None:
    tree = ET.parse(src)
    robot = tree.getroot()
    for link in robot.findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
    seen = set()
    for joint in robot.findall("joint"):
        name = joint.get("name")
        if name in seen:
            robot.remove(joint)
        seen.add(name)
    platform = next(l for l in robot.findall("link") if l.get("name") == "platform")
    for col in platform.findall("collision"):
        platform.remove(col)
    col = ET.SubElement(platform, "collision")
    ET.SubElement(col, "origin", xyz="0 0 0", rpy="0 0 0")
    geom = ET.SubElement(col, "geometry")
    ET.SubElement(geom, "box", size=" ".join(f"{v:g}" for v in PLATFORM))
    joint = next(j for j in robot.findall("joint") if j.get("name") == "platform_to_base")
    origin = joint.find("origin")
    origin.set("xyz", f"0 0 {BASE_TOP_Z + PLATFORM[2] / 2:g}")
    origin.set("rpy", "0 0 0")
    ET.indent(tree, space="  ")
    header = (
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
        "<!-- Cleaned from the LocoWM authors' go2w.urdf by assets/tools/clean_urdf.py:\n"
        "     visuals dropped, radar_joint de-duplicated, platform collision = 0.30 x 0.20 x 0.01 m box\n"
        "     on the base top face. All inertial and joint data are verbatim. -->\n"
    )
    body = ET.tostring(robot, encoding="unicode")
    with open(dst + ".tmp", "w") as f:
        f.write(header + body + "\n")
    import os
    os.replace(dst + ".tmp", dst)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
