use clap::Parser;

fn main() {
    let cli = mimic::cli::Cli::parse();
    if let Err(message) = mimic::cli::run(cli) {
        eprintln!("mimic: {message}");
        std::process::exit(1);
    }
}
