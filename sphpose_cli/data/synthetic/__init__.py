"""The embedded default dataset (issue #3): procedural objects, renderer, scenes, ``prepare synthetic``.

Entry points: :func:`sphpose_cli.data.synthetic.prepare.prepare_synthetic`,
:func:`sphpose_cli.data.synthetic.render.make_renderer`,
:func:`sphpose_cli.data.synthetic.overlay.render_overlay`. See ``docs/synthetic.md``.
"""
