# Furniture classes of the navigation world: footprint in metres (length along the
# object's own x axis, width along its y axis; circles have one diameter) and height.
# Generators jitter sizes by up to `size_jitter` (a fraction) around these values.
size_jitter: 0.15
classes:
  - {name: box, shape: box, length: 0.5, width: 0.5, height: 0.5}
  - {name: chair, shape: box, length: 0.5, width: 0.55, height: 0.9}
  - {name: table, shape: box, length: 1.2, width: 0.8, height: 0.75}
  - {name: shelf, shape: box, length: 1.0, width: 0.4, height: 1.8}
  - {name: cabinet, shape: box, length: 0.8, width: 0.5, height: 1.2}
  - {name: sofa, shape: box, length: 1.8, width: 0.8, height: 0.8}
  - {name: plant, shape: circle, length: 0.6, width: 0.6, height: 1.1}
  - {name: bin, shape: circle, length: 0.4, width: 0.4, height: 0.6}
