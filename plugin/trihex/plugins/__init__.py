"""Mitsuba 3 plugins: the ``trihex`` sampler and the ``trihex_envmap`` emitter."""
