# A small robot, for `frametree load docs/examples/tree.yaml` (the format: docs/cli.md).
# Every frame gives its pose in its parent, X_parent_frame: `translation` is the frame's
# origin in the parent (metres), the rotation the orientation of its axes in the parent.
authority: example-loader
frames:
  - name: world                      # a root: no parent, no pose
  - name: base_link
    parent: world
    translation: [2.0, 1.0, 0.0]
    rpy_deg: [0, 0, 90]              # roll, pitch, yaw in degrees (rpy: radians)
  - name: lidar
    parent: base_link
    translation: [0.2, 0.0, 0.4]
    quaternion: {w: 1, x: 0, y: 0, z: 0}   # named components, never a bare list
  - name: camera
    parent: base_link
    translation: [0.3, 0.0, 0.25]
    axis_angle: {axis: [0, 1, 0], angle_deg: 30}   # tilted 30° down about y
  - name: gripper                    # a dynamic frame: stamped samples, interpolated
    parent: base_link
    kind: dynamic
    samples:
      - stamp: "2026-01-01T00:00:00Z"
        translation: [0.5, 0.0, 0.3]
      - stamp: "2026-01-01T00:00:01Z"
        translation: [0.7, 0.0, 0.3]
        rpy: [0, 0, 0.5]             # radians
