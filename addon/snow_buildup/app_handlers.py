"""Adding and removing bpy.app.handlers, for the modules that keep state in step with the file
(geometry_watch, cache_sync): each lists its (handler list name, function) pairs once."""

import bpy


def add(pairs):
    for name, handler in pairs:
        getattr(bpy.app.handlers, name).append(handler)


def remove(pairs):
    for name, handler in pairs:
        handlers = getattr(bpy.app.handlers, name)
        if handler in handlers:
            handlers.remove(handler)
