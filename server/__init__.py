"""ipwec server: the REST API, job runner and 3D view over the model package.

Not built yet (see the open issues). It will call ``model`` through one thin service layer;
``model`` never imports it.
"""
