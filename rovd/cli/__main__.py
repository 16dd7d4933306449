from rovd.cli.app import main

raise SystemExit(main())
