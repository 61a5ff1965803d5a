from neuralpd.cli import main

main()  # as the console script: signals unwind, exit 130 / 143
