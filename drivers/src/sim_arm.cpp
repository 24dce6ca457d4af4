// implemented by the drivers work
