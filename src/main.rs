fn main() {
    std::process::exit(lightbake::cli::run());
}
