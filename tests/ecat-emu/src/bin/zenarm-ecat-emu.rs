//! `zenarm-ecat-emu --interface <if> [--robot rx60] [--drives 6]`: emulated CiA 402 drives
//! answering an EtherCAT MainDevice on a network interface (a veth end in a test's network
//! namespace; never a real plant network).
//!
//! Commands on standard input, one per line (drives numbered from 1):
//! `fault <n> <code>` (a CiA 402 error code, hex), `clear <n>`, `drop <n>`, `restore <n>`,
//! `lose <frames>`, `quit`. Events on standard output, one per line, times in Unix ns:
//! `ready <drives>`, `al <n> <status> <code> <t>`, `power-cut <n> <t>`, `power-on <n> <t>`,
//! `ok <command>` / `error <words>`.

fn main() {
    if let Err(e) = zenarm_ecat_emu::cli::run(std::env::args().skip(1).collect()) {
        eprintln!("zenarm-ecat-emu: {e}");
        std::process::exit(1);
    }
}
