use crate::args::CompareArgs;

pub fn run(_args: &CompareArgs) -> anyhow::Result<()> {
    anyhow::bail!("lmm-cli compare is not implemented yet")
}
