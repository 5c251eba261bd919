"""The Blender side: the scene binding, handlers, properties, preferences, the version
differences (compat), the renderers and the command line. The only package that imports bpy
(with operators/ and panels/)."""
